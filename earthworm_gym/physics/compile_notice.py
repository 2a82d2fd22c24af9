"""One line on stderr when the physics kernels are compiled (the first run after an install).

Numba compiles the kernels on their first call and caches the machine code next to the
sources (``cache=True``), so only the first run after an install or an edit of a kernel
waits for it; later processes load the cache in about a second. So that the wait is not
silent, the first compilation of one of this package's kernels in a process issues one
:class:`CompileNotice` (a ``UserWarning``), printed as one line on stderr.
Silence it with ``warnings.filterwarnings("ignore", category=CompileNotice)`` or
``python -W ignore::UserWarning``. ``benchmarks/compile_times.py`` measures the wait.
"""

from __future__ import annotations

import warnings

from numba.core import event

__all__ = ["CompileNotice"]

_PACKAGE = __name__.split(".")[0]


class CompileNotice(UserWarning):
    """The physics kernels are being compiled (once per install; then cached)."""


class _FirstCompile(event.Listener):
    """Warns at the first ``numba:compile`` event of one of the package's kernels (Numba
    fires the event only when it compiles, not when it loads the cache), then retires."""

    def on_start(self, ev: event.Event) -> None:
        module = getattr(ev.data["dispatcher"].py_func, "__module__", "") or ""
        if module.split(".")[0] != _PACKAGE:
            return
        event.unregister("numba:compile", self)
        # one line: attributed to the package rather than to a frame deep inside Numba
        warnings.warn_explicit(
            "compiling the physics kernels for this machine, a one-time wait of tens of "
            "seconds per kind of call (environment step, vector step, simulate); the "
            "machine code is cached, later runs start in about a second",
            CompileNotice, filename=_PACKAGE, lineno=0, module=_PACKAGE)

    def on_end(self, ev: event.Event) -> None:
        pass


event.register("numba:compile", _FirstCompile())
