"""The hand-designed controllers a residual policy can learn on (``env.residual`` of a
training config; :mod:`earthworm_gym.wrappers`).

``env.residual: {controller: NAME, scale: S}`` makes the learner's action a correction of
at most ``S`` on the controller's (``u = clip(u_controller + S a, -1, 1)``): training runs
on :class:`earthworm_gym.wrappers.ResidualVectorAction`, and the evaluation
(:func:`agents.evaluate.load_learned_policy`) adds the controller back with
:class:`earthworm_gym.wrappers.ResidualPolicy`, so that every table compares full policies
on the plain environment.

Controllers, by name (:data:`CONTROLLERS`):

* ``heading_feedback``: :class:`earthworm_gym.policies.HeadingFeedbackController` on the
  CMA-ES straight gait (the 0.8 s square wave) with the gain and look-ahead tuned for
  StraightFault-v0 (:data:`agents.evaluate.faults.FEEDBACK`): the feedback baseline of the
  fault evaluation, so that a residual policy starts where that baseline is;
* ``straight_gait``: the same square wave open loop
  (:class:`earthworm_gym.policies.GaitPolicy`), the strongest open-loop gait on the
  terrain floors (docs/results.md, "Robustness to terrain");
* ``command_controller``: :class:`earthworm_gym.policies.CommandController` with its
  defaults (the Command-v0 baseline: its gait library, looked up and corrected by feedback).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

from earthworm_gym import checks
from earthworm_gym.params import RobotParams

__all__ = ["CONTROLLERS", "check_residual", "residual_controller"]


def _straight_gait() -> Any:
    """The CMA-ES straight gait (the 0.8 s square wave, all segments together)."""
    from agents import optimize_gait

    result = optimize_gait.load_result("straight")
    if result is None:
        raise ValueError("env.residual: the CMA-ES straight gait "
                         "(agents/data/optimized_gaits/straight.json) is missing")
    return result["best"]["gait_object"]


def _heading_feedback(params: RobotParams, dt: float,
                      observation_names: Sequence[str]) -> Any:
    from agents.evaluate.faults import FEEDBACK
    from earthworm_gym.policies import HeadingFeedbackController

    return HeadingFeedbackController(_straight_gait(), params, dt, observation_names,
                                     **FEEDBACK)


def _open_loop_straight(params: RobotParams, dt: float,
                        observation_names: Sequence[str]) -> Any:
    from earthworm_gym.policies import GaitPolicy

    return GaitPolicy(_straight_gait(), params, dt)


def _command_controller(params: RobotParams, dt: float,
                        observation_names: Sequence[str]) -> Any:
    from earthworm_gym.policies import CommandController

    return CommandController(params, dt, observation_names)


#: name -> ``(params, dt s, observation_names) -> controller``.
CONTROLLERS: dict[str, Callable[[RobotParams, float, Sequence[str]], Any]] = {
    "heading_feedback": _heading_feedback,
    "straight_gait": _open_loop_straight,
    "command_controller": _command_controller,
}


def check_residual(name: str, value: Mapping[str, Any] | None) -> None:
    """Refuse an ``env.residual`` that is not ``None`` or ``{controller: one of
    CONTROLLERS, scale: a number in (0, 2]}``, naming the field."""
    if value is None:
        return
    keys = {"controller", "scale"}
    if not isinstance(value, Mapping) or set(value) != keys:
        raise ValueError(f"{name} = {value!r}: must be null or a mapping with exactly the "
                         f"keys {sorted(keys)}")
    checks.one_of(f"{name}.controller", value["controller"], sorted(CONTROLLERS))
    scale = value["scale"]
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not 0 < scale <= 2:
        raise ValueError(f"{name}.scale = {scale!r}: must be a number in (0, 2]")


def residual_controller(residual: Mapping[str, Any], params: RobotParams, dt: float,
                        observation_names: Sequence[str]) -> Any:
    """The controller of a checked ``env.residual`` for the robot ``params`` at the control
    period ``dt`` (s), reading the columns ``observation_names``."""
    return CONTROLLERS[residual["controller"]](params, dt, observation_names)
