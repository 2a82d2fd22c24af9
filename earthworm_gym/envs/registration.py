"""Registration of the environments with Gymnasium (done when this module is imported,
that is on ``import earthworm_gym``).

| id | entry point | vector entry point | max_episode_steps |
|---|---|---|---|
| ``earthworm_gym/Straight-v0`` | ``StraightEnv`` | ``StraightVectorEnv`` | 300 (30 s) |
| ``earthworm_gym/Turn-v0`` | ``TurnEnv`` | ``TurnVectorEnv`` | 600 (60 s) |
| ``earthworm_gym/Turn-v1`` | ``TurnV1Env`` | ``TurnV1VectorEnv`` | 600 (60 s) |
| ``earthworm_gym/Waypoint-v0`` | ``WaypointEnv`` | ``WaypointVectorEnv`` | 1000 (100 s) |
| ``earthworm_gym/StraightTerrain-v0`` | ``StraightEnv`` | ``StraightVectorEnv`` | 300 (30 s) |

(seconds at the default dt = 0.1 s.) Turn-v1 scores the body heading (the plates' mean
heading) where Turn-v0 scores the head plate's; v0 stays registered, unchanged, for the
policies trained on it. StraightTerrain-v0 is Straight on random terrain: each episode,
each robot draws a field of friction patches or of stripes across its path
(:data:`STRAIGHT_TERRAIN`, :mod:`earthworm_gym.terrain`), for training robust gaits; its
``terrain`` keyword argument replaces that default.

``gym.make(id, **kwargs)`` wraps the single environment in ``TimeLimit``;
``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point", **kwargs)``
builds the native vector environment, which receives ``max_episode_steps`` (from the
spec, or from the caller's kwargs) and handles truncation itself.
"""

from __future__ import annotations

import gymnasium as gym

from . import straight, turn, waypoint

__all__ = ["ENV_IDS", "STRAIGHT_TERRAIN", "register_envs"]

#: StraightTerrain-v0's terrain: per episode, random patches (factors 0.2 to 2) or stripes
#: (0.3 and 1.5, 0.3 m wide) across the path, with equal probability.
STRAIGHT_TERRAIN = {"kind": "mixture", "of": [{"kind": "patches"}, {"kind": "stripes"}]}

# id -> (module of the single environment, its class, vector class, max_episode_steps,
# default keyword arguments)
_SPECS = {
    "earthworm_gym/Straight-v0": ("straight", "StraightEnv", "StraightVectorEnv",
                                  straight.MAX_EPISODE_STEPS, {}),
    "earthworm_gym/Turn-v0": ("turn", "TurnEnv", "TurnVectorEnv", turn.MAX_EPISODE_STEPS, {}),
    "earthworm_gym/Turn-v1": ("turn", "TurnV1Env", "TurnV1VectorEnv", turn.MAX_EPISODE_STEPS,
                              {}),
    "earthworm_gym/Waypoint-v0": ("waypoint", "WaypointEnv", "WaypointVectorEnv",
                                  waypoint.MAX_EPISODE_STEPS, {}),
    "earthworm_gym/StraightTerrain-v0": ("straight", "StraightEnv", "StraightVectorEnv",
                                         straight.MAX_EPISODE_STEPS,
                                         {"terrain": STRAIGHT_TERRAIN}),
}

#: The registered ids.
ENV_IDS = tuple(_SPECS)


def register_envs() -> None:
    """Register the ids of :data:`ENV_IDS` (idempotent)."""
    for env_id, (module, single, vector, steps, kwargs) in _SPECS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=f"earthworm_gym.envs.{module}:{single}",
            vector_entry_point=f"earthworm_gym.envs.vector:{vector}",
            max_episode_steps=steps,
            kwargs=kwargs,
        )


register_envs()
