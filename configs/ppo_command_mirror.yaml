# PPO on earthworm_gym/Command-v0 with a left-right mirror-symmetric policy
# (ppo.mirror_symmetric; earthworm_gym/integrations/mirror.py): configs/ppo_command.yaml
# otherwise, the first run of the symmetric chain (then ppo_command_mirror_sharp.yaml and
# ppo_command_mirror_sharp2.yaml, the tracking sigmas narrowed as in the shipped chain).
# python -m agents.train configs/ppo_command_mirror.yaml --seed 0 --out runs/command_mirror/s0   # 6M + 4M steps
env:
  id: earthworm_gym/Command-v0
  num_envs: 64            # robots stepped in one Numba call
  max_episode_steps: 600  # 60 s episodes at dt = 0.1 s, about 12 commands
  kwargs:
    dt: 0.1
    gait_clock_period: 0.8            # s: the phase of a 0.8 s clock, observed
    ctrl_cost_weight: 0.001          # the action-rate cost
    mean_command_interval: 5.0
    speed_sigma: 0.002                # (m/s)^2: 45 mm/s of error gives exp(-1)
    yaw_rate_sigma: 0.004             # (rad/s)^2: 3.6 deg/s gives exp(-1)
    energy_cost_weight: 10.0
robot:
  config: null            # the package's default robot (configs/robot.yaml is a copy to edit)
  overrides: {}
ppo:
  learning_rate: 0.0003
  lr_schedule: linear     # decays to 0 over total_timesteps (rl-zoo's lin_3e-4)
  n_steps: 128
  batch_size: 2048
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch: [64, 64]
  log_std_init: -0.5
  activation: tanh
  # exploration noise coloured in time (earthworm_gym/integrations/colored_noise.py): pink noise, power ~ 1/f,
  # explores holding an actuator target over several steps, which white noise at 0.1 s
  # does not (earthworm_gym/pretrained/straight/TRAINING.md); sequences of 1000 steps (100 s)
  noise_beta: 1.0
  noise_steps: 1000
  mirror_symmetric: true  # mean(M x) = P mean(x), value(M x) = value(x)
finetune:                 # second stage, from the first stage's best model (learning curves
  total_timesteps: 4000000  # still rising at 6M steps)
  learning_rate: 0.0001
  lr_schedule: linear     # from 1e-4 to 0 over this stage
  noise_beta: 1.0         # pink noise still
normalize:
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
train:
  total_timesteps: 6000000
  seed: 0
  eval_every: 20000
  eval_episodes: 8
  checkpoint_every: 100000
  torch_threads: 1
  physics_threads: 1      # Numba threads for the physics (null: all cores); 1 is faster when
                          # the 2 cores are shared with PPO and other jobs, and results do not depend on it
  progress_bar: false
