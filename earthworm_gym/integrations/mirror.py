"""Left-right mirror symmetry for PPO's actor and critic.

The robot, its floor and the Straight and Command tasks are symmetric under the reflection
in the body's long axis: the mirrored robot (each segment's actuators a and b swapped) on
the mirrored floor under the mirrored command moves as the mirror image of the original
(the physics kernels repeat it bit for bit, ``tests/test_mirror.py``). A policy that is
not symmetric can learn a bias, a yaw drift under a straight command that it has no reason
to correct, that a symmetric policy cannot have: from a straight start under a zero yaw
command its actuators a and b receive equal targets, and the robot moves straight (exactly
in ``tests/test_mirror.py``, at any start heading; in general to the rounding of the
rotation into the world frame).

:class:`MirrorSymmetricPolicy` makes PPO's policy equivariant and its value invariant by
construction (as in the symmetric networks of legged-robot learning, e.g. Mittal et al.,
"Symmetry Considerations for Learning Task Symmetric Robot Policies", ICRA 2024): with
``f`` the usual MLP, ``M`` the observation's mirror and ``P`` the action's,

    mean(x) = (f(x) + P f(M x)) / 2,   value(x) = (V(x) + V(M x)) / 2,

and the standard deviation of each actuator's action tied to its mirror's. Then
``mean(M x) = P mean(x)`` exactly (float addition commutes). ``M`` acts on the
*normalised* observation, so the normalisation must commute with the mirror:
:class:`MirroredRunningMeanStd` (for ``VecNormalize.obs_rms``) accumulates every batch and
its mirror image and keeps its mean and variance symmetric, so that normalising a
mirrored observation is mirroring the normalised one, exactly.

Both classes live in the package so that a saved model and its statistics load with plain
``PPO.load`` and ``VecNormalize.load``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.distributions import DiagGaussianDistribution
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.torch_layers import FlattenExtractor
from torch import nn

from .colored_noise import ColoredNoisePolicy

__all__ = ["MirrorSymmetricPolicy", "MirroredRunningMeanStd", "check_mirror"]

#: the latents of an observation and of its mirror image, each (B, d)
Latents = tuple[th.Tensor, th.Tensor]


def check_mirror(perm: Sequence[int], sign: Sequence[float] | None = None,
                 name: str = "mirror") -> tuple[np.ndarray, np.ndarray]:
    """``perm`` (D,) and ``sign`` (D,) as arrays, checked to be a signed permutation that
    is its own inverse (``perm[perm] = id``, ``sign[perm] = sign``, signs +-1); ``sign``
    None: all +1. ``ValueError`` naming ``name`` otherwise."""
    p = np.asarray(perm)
    if p.ndim != 1 or p.size == 0 or not np.issubdtype(p.dtype, np.integer):
        raise ValueError(f"{name} permutation: a non-empty 1-D integer sequence, got {perm!r}")
    p = p.astype(np.int64)
    s = np.ones(p.size) if sign is None else np.asarray(sign, dtype=np.float64)
    if s.shape != p.shape or not np.all(np.abs(s) == 1.0):
        raise ValueError(f"{name} signs: {p.size} values, each +1 or -1, got {sign!r}")
    if not np.array_equal(np.sort(p), np.arange(p.size)) or not np.array_equal(p[p], np.arange(p.size)):
        raise ValueError(f"{name} permutation {p.tolist()}: must be a permutation of "
                         f"0..{p.size - 1} that is its own inverse")
    if not np.array_equal(s[p], s):
        raise ValueError(f"{name} signs {s.tolist()}: a column and its mirror must share a sign")
    return p, s


class MirroredRunningMeanStd(RunningMeanStd):
    """SB3's ``RunningMeanStd`` of observations, kept symmetric under the mirror
    ``x -> sign * x[perm]``: each batch is accumulated with its mirror image, and the mean
    and variance are then symmetrised exactly (``mean = sign * mean[perm]``, ``var =
    var[perm]``; a column that is its own mirror with sign -1 has mean 0)."""

    def __init__(self, perm: Sequence[int], sign: Sequence[float], epsilon: float = 1e-4,
                 shape: tuple[int, ...] = ()) -> None:
        super().__init__(epsilon=epsilon, shape=shape)
        self.perm, self.sign = check_mirror(perm, sign, "observation mirror")
        if self.mean.shape != self.perm.shape:
            raise ValueError(f"observation mirror: {self.perm.size} columns for statistics "
                             f"of shape {self.mean.shape}")

    def update(self, arr: np.ndarray) -> None:
        arr = np.asarray(arr, dtype=np.float64)
        super().update(np.concatenate([arr, arr[:, self.perm] * self.sign]))

    def update_from_moments(self, batch_mean: np.ndarray, batch_var: np.ndarray,
                            batch_count: float) -> None:
        """SB3's update (also what ``combine`` calls), then the statistics symmetrised."""
        super().update_from_moments(batch_mean, batch_var, batch_count)
        self.mean = 0.5 * (self.mean + self.sign * self.mean[self.perm])
        self.var = 0.5 * (self.var + self.var[self.perm])

    def copy(self) -> MirroredRunningMeanStd:
        new = MirroredRunningMeanStd(self.perm, self.sign, shape=self.mean.shape)
        new.mean, new.var, new.count = self.mean.copy(), self.var.copy(), float(self.count)
        return new


class _MirrorExtractor(nn.Module):
    """SB3's ``MlpExtractor`` applied to the features and to their mirror image: latents
    ``(h(x), h(M x))``, each (B, d) (``latent_dim_*`` stay ``d``, what the heads read)."""

    def __init__(self, base: nn.Module, perm: np.ndarray, sign: np.ndarray) -> None:
        super().__init__()
        self.base = base
        self.latent_dim_pi = base.latent_dim_pi
        self.latent_dim_vf = base.latent_dim_vf
        self.register_buffer("perm", th.as_tensor(perm, dtype=th.long), persistent=False)
        self.register_buffer("sign", th.as_tensor(sign, dtype=th.float32), persistent=False)

    @property
    def policy_net(self) -> nn.Module:  # the MLPs, where code that reads SB3's extractor looks
        return self.base.policy_net

    @property
    def value_net(self) -> nn.Module:
        return self.base.value_net

    def mirror(self, features: th.Tensor) -> th.Tensor:
        return features[:, self.perm] * self.sign

    # Two calls of the same shape, not one of twice the batch, and two separate tensors: a
    # row's result then does not depend on where it sits (BLAS kernels may round rows
    # differently by position or alignment), so that mirrored inputs give bit-identical
    # latents.
    def forward(self, features: th.Tensor) -> tuple[Latents, Latents]:
        return self.forward_actor(features), self.forward_critic(features)

    def forward_actor(self, features: th.Tensor) -> Latents:
        return (self.base.forward_actor(features),
                self.base.forward_actor(self.mirror(features)))

    def forward_critic(self, features: th.Tensor) -> Latents:
        return (self.base.forward_critic(features),
                self.base.forward_critic(self.mirror(features)))


class _MirrorHead(nn.Module):
    """A linear head on the latents ``(h(x), h(M x))`` of :class:`_MirrorExtractor`:
    ``(head(h(x)) + head(h(M x))[:, perm]) / 2``, ``perm`` the output's mirror (None: the
    value's, invariant)."""

    def __init__(self, head: nn.Linear, perm: np.ndarray | None) -> None:
        super().__init__()
        self.head = head
        self.register_buffer("perm", None if perm is None else th.as_tensor(perm, dtype=th.long),
                             persistent=False)

    def forward(self, latent: Latents) -> th.Tensor:
        own, mirrored = self.head(latent[0]), self.head(latent[1])  # one call each, as above
        if self.perm is not None:
            mirrored = mirrored[:, self.perm]
        return 0.5 * (own + mirrored)


class MirrorSymmetricPolicy(ColoredNoisePolicy):
    """:class:`~earthworm_gym.integrations.colored_noise.ColoredNoisePolicy` whose action
    mean is equivariant and value invariant under the left-right mirror (module docstring).

    Extra keyword arguments (``policy_kwargs``, saved with the model): ``obs_mirror_perm``
    and ``obs_mirror_sign`` (D,), the observation's mirror ``x -> sign * x[perm]``
    (``env.unwrapped.robots.observation_mirror()``), and ``action_mirror_perm`` (A,), the
    action's (``robots.action_mirror()``). The observations it reads must be normalised by
    statistics that commute with the mirror (:class:`MirroredRunningMeanStd`), or not at
    all. Only a diagonal Gaussian action (a ``Box`` action space) is supported.
    """

    def __init__(self, *args: Any, obs_mirror_perm: Sequence[int] = (),
                 obs_mirror_sign: Sequence[float] = (), action_mirror_perm: Sequence[int] = (),
                 **kwargs: Any) -> None:
        # _build (inside super().__init__) reads them
        self._obs_mirror = check_mirror(obs_mirror_perm, obs_mirror_sign, "observation mirror")
        self._action_mirror = check_mirror(action_mirror_perm, None, "action mirror")[0]
        super().__init__(*args, **kwargs)
        obs_dim = int(np.prod(self.observation_space.shape))
        act_dim = int(np.prod(self.action_space.shape))
        if self._obs_mirror[0].size != obs_dim or self._action_mirror.size != act_dim:
            raise ValueError(f"mirror of {self._obs_mirror[0].size} observation and "
                             f"{self._action_mirror.size} action columns for spaces of "
                             f"{obs_dim} and {act_dim}")
        if not isinstance(self.action_dist, DiagGaussianDistribution):
            raise ValueError("MirrorSymmetricPolicy needs a Box action space (a diagonal Gaussian)")
        extractors = (self.features_extractor, self.pi_features_extractor,
                      self.vf_features_extractor)
        if not all(isinstance(e, FlattenExtractor) for e in extractors):
            raise ValueError("MirrorSymmetricPolicy mirrors the features as observations: it "
                             "needs SB3's FlattenExtractor (features_extractor_class)")
        self.register_buffer("_action_perm", th.as_tensor(self._action_mirror, dtype=th.long),
                             persistent=False)

    def _build(self, lr_schedule: Any) -> None:
        super()._build(lr_schedule)  # the MLP, the heads and the optimizer over their parameters
        self.mlp_extractor = _MirrorExtractor(self.mlp_extractor, *self._obs_mirror)
        self.action_net = _MirrorHead(self.action_net, self._action_mirror)
        self.value_net = _MirrorHead(self.value_net, None)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(obs_mirror_perm=self._obs_mirror[0].tolist(),
                    obs_mirror_sign=self._obs_mirror[1].tolist(),
                    action_mirror_perm=self._action_mirror.tolist())
        return data

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor) -> Any:
        mean = self.action_net(latent_pi)
        log_std = 0.5 * (self.log_std + self.log_std[self._action_perm])
        return self.action_dist.proba_distribution(mean, log_std)
