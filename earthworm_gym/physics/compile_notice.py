"""One line on stderr when the physics kernels are compiled (the first run after an install).

Numba compiles the kernels on their first call and caches the machine code next to the
sources (``cache=True``), so only the first run after an install or an edit of a kernel
waits for it; later processes load the cache in about a second. So that the wait is not
silent, the first compilation of one of this package's kernels in a process issues one
:class:`CompileNotice` (a ``UserWarning``), printed as one line on stderr.
The friction solve's rare stages, which few runs ever reach, are compiled on their first
use, not with the step (:func:`earthworm_gym.physics.dynamics.finish_deferred`); that
compilation issues one more notice. Silence both with
``warnings.filterwarnings("ignore", category=CompileNotice)`` or
``python -W ignore::UserWarning``. ``benchmarks/compile_times.py`` measures the waits.
"""

from __future__ import annotations

import warnings

from numba import types
from numba.core import event

__all__ = ["CompileNotice"]

_PACKAGE = __name__.split(".")[0]


class CompileNotice(UserWarning):
    """The physics kernels are being compiled (once per install; then cached)."""


class _OneNotice(event.Listener):
    """Issues its ``message`` as a :class:`CompileNotice` at the first ``numba:compile``
    event it ``matches`` (Numba fires the event only when it compiles, not when it loads
    the cache), then retires."""

    message = ""

    def matches(self, ev: event.Event) -> bool:
        raise NotImplementedError

    def on_start(self, ev: event.Event) -> None:
        if not self.matches(ev):
            return
        event.unregister("numba:compile", self)
        # one line: attributed to the package rather than to a frame deep inside Numba
        warnings.warn_explicit(self.message, CompileNotice, filename=_PACKAGE, lineno=0,
                               module=_PACKAGE)

    def on_end(self, ev: event.Event) -> None:
        pass


class _FirstCompile(_OneNotice):
    """The first compilation of one of the package's kernels."""

    message = ("compiling the physics kernels for this machine, a one-time wait of tens of "
               "seconds per kind of call (environment step, vector step, simulate); the "
               "machine code is cached, later runs start in about a second")

    def matches(self, ev: event.Event) -> bool:
        module = getattr(ev.data["dispatcher"].py_func, "__module__", "") or ""
        return module.split(".")[0] == _PACKAGE


class _RareCompile(_OneNotice):
    """The friction solve's rare stages (``friction._rare_stages`` for ``rare=True``),
    compiled the first time a run needs them."""

    message = ("a physics step needs the friction solve's rare stages (a few steps in a "
               "million): compiling them and a kernel that uses them, a one-time wait of "
               "10 to 20 seconds; the machine code is cached")

    def matches(self, ev: event.Event) -> bool:
        func = ev.data["dispatcher"].py_func
        return (getattr(func, "__module__", "") == f"{_PACKAGE}.physics.friction"
                and func.__name__ == "_rare_stages"
                and not isinstance(ev.data["args"][0], types.NoneType))


event.register("numba:compile", _FirstCompile())
event.register("numba:compile", _RareCompile())
