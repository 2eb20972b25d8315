"""The former path of :mod:`hinfwalk.design.backends.native.kernel` (the native solver's
compiled iteration): importing this module gives that module itself, so a name set here
(``monkeypatch.setattr(native_jit, "ready", ...)``) is set where the solver reads it."""

import sys

from hinfwalk.design.backends.native import kernel

sys.modules[__name__] = kernel
