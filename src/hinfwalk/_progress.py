"""Progress on long runs: a bar on stderr when it is a terminal, silence with ``--quiet``.

:func:`track` wraps a loop in a `tqdm <https://tqdm.github.io>`_ bar that shows what
is done, what is left and the rate. The bar is drawn only when its stream (stderr by
default) is a terminal and the CLI's ``--quiet`` is off, so logs, pipes and CI stay
clean. :func:`say` prints a progress line without breaking a bar that is drawn.
"""

from __future__ import annotations

import shutil
import sys
from collections.abc import Iterable, Iterator
from typing import Any, TextIO, TypeVar

__all__ = ["bar_enabled", "is_quiet", "say", "set_quiet", "track"]

T = TypeVar("T")

_QUIET = False
_ACTIVE = 0  # bars now drawn


def set_quiet(quiet: bool) -> None:
    """Turn every progress bar and progress line off (``--quiet``) or on."""
    global _QUIET
    _QUIET = bool(quiet)


def is_quiet() -> bool:
    """Whether ``--quiet`` is in force."""
    return _QUIET


def bar_enabled(file: TextIO | None = None) -> bool:
    """Whether a bar would be drawn on ``file`` (default stderr)."""
    stream = sys.stderr if file is None else file
    if _QUIET:
        return False
    try:
        tty = bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
    if not tty:
        return False
    try:
        import tqdm  # noqa: F401
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return False
    return True


def track(
    iterable: Iterable[T],
    *,
    desc: str = "",
    total: int | None = None,
    unit: str = "it",
    leave: bool = False,
    file: TextIO | None = None,
) -> Iterator[T]:
    """Iterate over ``iterable``, drawing a progress bar when :func:`bar_enabled`.

    Parameters
    ----------
    iterable
        The loop's items.
    desc : str
        What the loop does (shown before the bar).
    total : int, optional
        Number of items (default ``len(iterable)`` when it has one).
    unit : str
        Name of one item in the rate (``"design"``, ``"run"``).
    leave : bool
        Keep the finished bar on screen (default: erase it; the outer bar stays).
    file : text stream, optional
        Where to draw (default stderr).

    Yields
    ------
    The items of ``iterable``, unchanged.
    """
    global _ACTIVE
    stream = sys.stderr if file is None else file
    if not bar_enabled(stream):
        yield from iterable
        return
    from tqdm import tqdm

    if total is None and hasattr(iterable, "__len__"):
        total = len(iterable)  # type: ignore[arg-type]
    _ACTIVE += 1
    try:
        # the terminal's size, or 80 x 24 where it reports none (a pty without a size,
        # where tqdm would draw a zero-width bar and hide every bar below row 0)
        size = shutil.get_terminal_size((80, 24))
        with tqdm(iterable, desc=desc, total=total, unit=unit, leave=leave, file=stream,
                  ncols=size.columns or 80, nrows=size.lines or 24) as bar:
            yield from bar
    finally:
        _ACTIVE -= 1


def say(message: str, *, file: TextIO | None = None, **_: Any) -> None:
    """Print one progress line on stderr (nothing with ``--quiet``), above any bar."""
    if _QUIET:
        return
    stream = sys.stderr if file is None else file
    if _ACTIVE:
        from tqdm import tqdm

        tqdm.write(message, file=stream)
        return
    print(message, file=stream, flush=True)
