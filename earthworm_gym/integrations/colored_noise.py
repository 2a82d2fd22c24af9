"""Temporally coloured exploration noise for PPO's Gaussian policy.

SB3's PPO explores with white Gaussian noise: every control step draws a new, independent
perturbation of the action. A gait is a decision about *when* to reverse the actuators,
and white noise at 0.1 s almost never delays two reversals in a row, the change that
leads from a short stroke cycle to a longer, full-stroke one (see
``agents/pretrained/straight/TRAINING.md``). Power-law ("coloured") noise with power
spectral density ``S(f) ~ f^-beta`` has the same per-step distribution, N(0, 1), but more
of its power at low frequencies: beta = 0 is white noise, beta = 1 pink, beta = 2
red (Brownian-like). Pink noise was found a good default for continuous-control
exploration by Eberhard et al., "Pink Noise Is All You Need: Colored Noise Exploration in
Deep Reinforcement Learning" (ICLR 2023).

:class:`ColoredNoisePolicy` is SB3's ``ActorCriticPolicy`` whose rollout actions are
``mean + std * eps_t``, with ``eps_t`` the next column of one coloured sequence per robot
and action dimension (instead of a fresh white draw). The action's log-probability is
that of the same diagonal Gaussian, so PPO's ratio and its clipping are unchanged: the
per-step marginal of the noise is exactly the policy's Gaussian, and, as in the paper,
the correlation between steps is not part of the likelihood. Only the rollout sampling
(``forward``) changes: ``predict(deterministic=True)``, used for evaluation, returns the
mean action as before, and ``predict(deterministic=False)`` still draws white noise.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy

#: allowed range of the spectral exponent beta
BETA_RANGE = (0.0, 3.0)


def check_beta(beta: float) -> None:
    """Raise ``ValueError`` unless ``beta`` is in :data:`BETA_RANGE`."""
    if not BETA_RANGE[0] <= beta <= BETA_RANGE[1]:
        raise ValueError(f"noise beta = {beta!r}: must be in [{BETA_RANGE[0]}, {BETA_RANGE[1]}]")


def powerlaw_noise(beta: float, n_sequences: int, steps: int, rng: np.random.Generator) -> np.ndarray:
    """``(n_sequences, steps)`` Gaussian sequences with power spectral density ~ f^-beta.

    White Gaussian noise shaped in the frequency domain (the method of Timmer and Koenig,
    1995): the Fourier amplitudes at frequencies f = k / steps (cycles per step) are
    scaled by f^(-beta / 2), the zero frequency by the lowest non-zero one's factor, so
    the longest correlation time is about ``steps``. Each sequence is then shifted and
    scaled to zero mean and unit variance exactly, so that a sequence's samples have
    the marginal N(0, 1) on average over the sequence.
    """
    check_beta(beta)
    if steps < 4 or n_sequences < 1:
        raise ValueError(f"need n_sequences >= 1 and steps >= 4, got {n_sequences}, {steps}")
    f = np.fft.rfftfreq(steps)
    f[0] = f[1]
    scale = f ** (-0.5 * beta)
    spec = rng.standard_normal((n_sequences, len(f))) + 1j * rng.standard_normal((n_sequences, len(f)))
    x = np.fft.irfft(spec * scale, n=steps, axis=-1)
    x -= x.mean(axis=-1, keepdims=True)
    x /= x.std(axis=-1, keepdims=True)
    return x


class ColoredNoisePolicy(ActorCriticPolicy):
    """``ActorCriticPolicy`` that explores with coloured noise (see the module docstring).

    Extra keyword arguments (``policy_kwargs``): ``noise_beta`` the spectral exponent
    (0 white, 1 pink, 2 red), ``noise_steps`` the length of each generated sequence in
    control steps (its lowest frequency), ``noise_seed`` the seed of the noise generator
    (the run's seed: seeded runs repeat). Robot ``i`` of the vector environment and
    action dimension ``j`` follow sequence ``(i, j)``; a new block of sequences is drawn
    every ``noise_steps`` rollout steps, independent of episode boundaries.
    """

    def __init__(self, *args: Any, noise_beta: float = 1.0, noise_steps: int = 1000,
                 noise_seed: int = 0, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        if self.use_sde:
            raise ValueError("ColoredNoisePolicy does not combine with use_sde")
        powerlaw_noise(noise_beta, 1, max(4, int(noise_steps)), np.random.default_rng(0))  # checks
        self.noise_beta = float(noise_beta)
        self.noise_steps = int(noise_steps)
        self.noise_seed = int(noise_seed)
        self._rng = np.random.default_rng(self.noise_seed)
        self._block: np.ndarray | None = None  # (n_envs, action_dim, noise_steps)
        self._t = 0

    def _get_constructor_parameters(self) -> dict[str, Any]:
        """SB3's constructor arguments of a saved policy (``policy.save`` / ``.load``), the
        noise settings included, so that a policy saved alone reloads with its colour."""
        data = super()._get_constructor_parameters()
        data.update(noise_beta=self.noise_beta, noise_steps=self.noise_steps,
                    noise_seed=self.noise_seed)
        return data

    def set_noise_beta(self, beta: float) -> None:
        """Switch to spectral exponent ``beta`` (checked); the next column starts a new block."""
        check_beta(beta)
        self.noise_beta = float(beta)
        self._block = None

    def reseed_noise(self, steps: int) -> None:
        """Key the noise generator to the step count ``steps`` (a training's control steps
        so far, all robots): seed it from ``(noise_seed, steps)`` and start a new block. A
        run that starts at ``steps`` (resumed from a checkpoint, or a fine-tuning run
        initialised from another run that ended there) thus continues the training's noise
        stream instead of replaying the noise drawn from ``noise_seed`` at step 0 (it is
        still not bit-identical to an uninterrupted run, whose generator states a checkpoint
        does not keep)."""
        self._rng = np.random.default_rng([self.noise_seed, int(steps)])
        self._block = None

    def next_noise(self, n_envs: int) -> th.Tensor:
        """The next ``(n_envs, action_dim)`` noise column (float32)."""
        dim = int(np.prod(self.action_space.shape))
        if self._block is None or self._t >= self.noise_steps or self._block.shape[0] != n_envs:
            x = powerlaw_noise(self.noise_beta, n_envs * dim, self.noise_steps, self._rng)
            self._block = x.reshape(n_envs, dim, self.noise_steps)
            self._t = 0
        eps = self._block[:, :, self._t]
        self._t += 1
        return th.as_tensor(eps, dtype=th.float32)

    def forward(self, obs: th.Tensor, deterministic: bool = False
                ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """SB3's ``forward`` (actions, values, log-probabilities), the noise coloured."""
        features = self.extract_features(obs)
        if self.share_features_extractor:
            latent_pi, latent_vf = self.mlp_extractor(features)
        else:
            pi_features, vf_features = features
            latent_pi = self.mlp_extractor.forward_actor(pi_features)
            latent_vf = self.mlp_extractor.forward_critic(vf_features)
        values = self.value_net(latent_vf)
        distribution = self._get_action_dist_from_latent(latent_pi)
        if deterministic:
            actions = distribution.mode()
        else:
            gaussian = distribution.distribution
            actions = gaussian.mean + gaussian.stddev * self.next_noise(obs.shape[0])
        log_prob = distribution.log_prob(actions)
        actions = actions.reshape((-1, *self.action_space.shape))
        return actions, values, log_prob
