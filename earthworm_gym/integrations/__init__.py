"""Adapters to other libraries, each behind its optional dependency.

* :mod:`.sb3` -- stable-baselines3: :class:`~.sb3.SB3VecEnvAdapter`, the native vector
  environment as an SB3 ``VecEnv`` (needs ``stable-baselines3``);
* :mod:`.colored_noise` -- :class:`~.colored_noise.ColoredNoisePolicy`, SB3's
  ``ActorCriticPolicy`` exploring with temporally coloured noise (needs ``torch``); the
  shipped policies are saved with it, so ``PPO.load`` finds it here.

Nothing in ``earthworm_gym`` outside this folder imports stable-baselines3 or torch.
"""
