"""``hinfwalk warmup``: compile the native solver's iteration now (or load it).

The native SDP solver's iteration is compiled with numba on first use and cached on
disk. A design never waits for that compile: where the compiled iteration is not cached
yet, the numpy iteration answers and a background process compiles it. This verb does
the compile in the foreground, ahead (after an install, in a container build, before a
timed benchmark), and says how long it took; a second call only loads it.
"""

from __future__ import annotations

import argparse

__all__ = ["run"]


def run(args: argparse.Namespace) -> int:
    from hinfwalk.design.backends import native
    from hinfwalk.design.backends.native import kernel

    if not kernel.AVAILABLE:
        print("numba is not installed: the native solver runs its numpy iteration "
              "(nothing to compile)")
        return 0
    cached = kernel.cached_on_disk()
    seconds = native.warm_up()
    how = "loaded from numba's on-disk cache" if cached else "compiled and cached on disk"
    print(f"native solver's compiled iteration {how} in {seconds:.1f} s")
    return 0
