# ppo_command_mirror_sharp.yaml for the excess-energy chain (configs/ppo_command_mirror_excess_scratch.yaml):
# the same narrowing of the tracking sigmas, from runs/command_mirror_excess_scratch/s<seed>'s best model.
# python -m agents.train configs/ppo_command_mirror_excess_scratch_sharp.yaml --seed 0 --out runs/command_mirror_excess_scratch_sharp/s0   # 4M steps
env:
  id: earthworm_gym/Command-v0
  num_envs: 64
  max_episode_steps: 600  # 60 s episodes at dt = 0.1 s
  kwargs:
    dt: 0.1
    gait_clock_period: 0.8
    ctrl_cost_weight: 0.001
    mean_command_interval: 5.0
    speed_sigma: 0.0005               # (m/s)^2: 22 mm/s of error gives exp(-1)
    yaw_rate_sigma: 0.001             # (rad/s)^2: 1.8 deg/s gives exp(-1)
    energy_cost_weight: 50.0
    energy_cost: excess
robot:
  config: null
  overrides: {}
ppo:
  learning_rate: 0.0001
  lr_schedule: linear     # from 1e-4 to 0 over total_timesteps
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
  noise_beta: 1.0
  noise_steps: 1000
  mirror_symmetric: true
normalize:
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
train:
  total_timesteps: 4000000
  seed: 0
  eval_every: 20000
  eval_episodes: 8
  checkpoint_every: 100000
  torch_threads: 1
  physics_threads: 1
  progress_bar: false
  init_from: runs/command_mirror_excess_scratch/s{seed}/best_model.zip
