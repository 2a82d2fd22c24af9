env:
  id: earthworm_gym/Command-v0
  num_envs: 64
  max_episode_steps: 600
  kwargs:
    dt: 0.1
    gait_clock_period: 0.8
    ctrl_cost_weight: 0.001
    mean_command_interval: 5.0
    speed_sigma: 0.0005
    yaw_rate_sigma: 0.001
    energy_cost_weight: 50.0
    energy_cost: excess
  residual: null
robot:
  config: null
  overrides: {}
ppo:
  learning_rate: 0.0001
  lr_schedule: linear
  n_steps: 128
  batch_size: 2048
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  target_kl: null
  net_arch:
  - 64
  - 64
  log_std_init: -0.5
  use_sde: false
  sde_sample_freq: -1
  activation: tanh
  noise_beta: 1.0
  noise_steps: 1000
  mirror_symmetric: true
normalize:
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
finetune:
  total_timesteps: 0
  learning_rate: 0.0001
  lr_schedule: constant
  noise_beta: 0.0
train:
  total_timesteps: 4000000
  seed: 4
  eval_every: 20000
  eval_episodes: 8
  best_by: reward
  checkpoint_every: 100000
  torch_threads: 1
  physics_threads: 1
  progress_bar: false
  init_from: runs/command_mirror_excess_scratch/s{seed}/best_model.zip
