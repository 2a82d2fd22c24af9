"""Alias of :mod:`earthworm_gym.integrations.colored_noise`, where the policy class lives so
that saved models load with the package alone."""

from earthworm_gym.integrations.colored_noise import (  # noqa: F401
    BETA_RANGE,
    ColoredNoisePolicy,
    check_beta,
    powerlaw_noise,
)

__all__ = ["BETA_RANGE", "ColoredNoisePolicy", "check_beta", "powerlaw_noise"]
