"""Numba kernels of the robot's physics (no Gymnasium here).

* :mod:`.kinematics` -- trapezoid shape functions in the head frame (MODEL.md 2)
* :mod:`.actuator` -- the time-optimal servo model, evaluated exactly (MODEL.md 5)
* :mod:`.friction` -- the exact implicit Coulomb friction solve (MODEL.md 4, 6)
* :mod:`.dynamics` -- dynamic and kinematic steps, batched stepping, rollouts and
  the explicit RK4 validation integrator
"""

from .dynamics import (
    BODY_SIZE,
    MODEL_DYNAMIC,
    MODEL_KINEMATIC,
    MODELS,
    dynamic_step,
    explicit_rollout,
    kinematic_step,
    make_contact_state,
    make_workspace,
    rollout,
    step_batch,
    step_serial,
)

__all__ = [
    "BODY_SIZE", "MODELS", "MODEL_DYNAMIC", "MODEL_KINEMATIC", "dynamic_step",
    "explicit_rollout", "kinematic_step", "make_contact_state", "make_workspace", "rollout", "step_batch",
    "step_serial",
]
