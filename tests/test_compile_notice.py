"""The first compilation of a kernel says so once, as a CompileNotice the user can filter."""

from __future__ import annotations

import types
import warnings

from numba.core import event

from earthworm_gym import CompileNotice
from earthworm_gym.physics.compile_notice import _FirstCompile, _RareCompile


def _event(module: str, name: str = "f", args: tuple = ()) -> event.Event:
    dispatcher = types.SimpleNamespace(py_func=types.SimpleNamespace(__module__=module,
                                                                     __name__=name))
    return event.Event("numba:compile", event.EventStatus.START,
                       data={"dispatcher": dispatcher, "args": args})


def test_one_notice_for_the_package_kernels_and_none_for_others():
    listener = _FirstCompile()
    event.register("numba:compile", listener)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            listener.on_start(_event("numpy.something"))  # not ours: nothing, still listening
            assert caught == []
            assert listener in event._registered["numba:compile"]
            listener.on_start(_event("earthworm_gym.physics.friction"))
        assert len(caught) == 1 and issubclass(caught[0].category, CompileNotice)
        assert "cached" in str(caught[0].message)
        assert listener not in event._registered["numba:compile"]  # retired after one notice
    finally:
        if listener in event._registered["numba:compile"]:
            event.unregister("numba:compile", listener)


def test_the_notice_can_be_silenced_by_category():
    listener = _FirstCompile()
    event.register("numba:compile", listener)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warnings.filterwarnings("ignore", category=CompileNotice)
        listener.on_start(_event("earthworm_gym.envs.kernels"))
    assert caught == []


def test_one_notice_when_the_rare_friction_stages_compile():
    """The friction solve's rare stages compile apart, when a run first needs them: one
    notice then (the rare=True compile of friction._rare_stages), none for the fast path's
    rare=None version or any other function."""
    from numba import types as nb

    listener = _RareCompile()
    event.register("numba:compile", listener)
    friction = "earthworm_gym.physics.friction"
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            listener.on_start(_event(friction, "_rare_stages", (nb.none, nb.float64)))
            listener.on_start(_event(friction, "_polish", (nb.boolean,)))
            listener.on_start(_event("other.module", "_rare_stages", (nb.boolean,)))
            assert caught == []
            assert listener in event._registered["numba:compile"]
            listener.on_start(_event(friction, "_rare_stages", (nb.boolean, nb.float64)))
        assert len(caught) == 1 and issubclass(caught[0].category, CompileNotice)
        assert "rare stages" in str(caught[0].message)
        assert listener not in event._registered["numba:compile"]
    finally:
        if listener in event._registered["numba:compile"]:
            event.unregister("numba:compile", listener)
