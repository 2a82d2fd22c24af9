"""Numba kernels of the robot's physics (no Gymnasium here).

* :mod:`.kinematics` -- trapezoid shape functions in the head frame (docs/model.md,
  "Body kinematics")
* :mod:`.actuator` -- the time-optimal servo model, evaluated exactly ("Actuator model")
* :mod:`.friction` -- the exact implicit Coulomb friction solve ("Friction and its solve")
* :mod:`.dynamics` -- dynamic and kinematic steps ("Time integration", "Kinematic model"),
  batched stepping, rollouts and the explicit RK4 validation integrator
* :mod:`.stack` -- scratch arrays on the stack of a compiled kernel
* :mod:`.compile_notice` -- the one-line notices of the first compilation (and of the
  friction solve's rare stages, compiled when a run first needs them)
"""

from . import compile_notice as _compile_notice  # noqa: F401  (before any kernel runs)
from .compile_notice import CompileNotice
from .dynamics import (
    BODY_SIZE,
    MODELS,
    STEP_KERNELS,
    Workspace,
    dynamic_step,
    explicit_rollout,
    finish_deferred,
    kinematic_step,
    make_contact_state,
    make_workspace,
    rollout,
    rollout_kinematic,
    step_batch,
    step_batch_kinematic,
    step_serial,
    step_serial_kinematic,
)

__all__ = [
    "BODY_SIZE", "CompileNotice", "MODELS", "STEP_KERNELS", "dynamic_step", "explicit_rollout",
    "finish_deferred", "kinematic_step", "make_contact_state", "make_workspace", "rollout",
    "rollout_kinematic", "step_batch", "step_batch_kinematic", "step_serial",
    "step_serial_kinematic", "Workspace",
]
