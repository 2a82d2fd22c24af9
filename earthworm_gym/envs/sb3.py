"""Old import path of :mod:`earthworm_gym.integrations.sb3` (kept as an alias)."""

from ..integrations.sb3 import SB3VecEnvAdapter  # noqa: F401

__all__ = ["SB3VecEnvAdapter"]
