env:
  id: earthworm_gym/Waypoint-v0
  num_envs: 32
  max_episode_steps: 600
  kwargs:
    dt: 0.1
    gait_clock_period: null
    ctrl_cost_weight: 0.001
    randomize_friction:
    - 0.9
    - 1.1
    randomize_mass:
    - 0.9
    - 1.1
    randomize_physics_dt:
    - 0.25
    - 1.0
    n_waypoints: 3
    reach_radius: 0.05
    reach_bonus: 1.0
  residual: null
robot:
  config: null
  overrides: {}
ppo:
  learning_rate: 0.0003
  lr_schedule: linear
  n_steps: 128
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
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
  noise_beta: 0.0
  noise_steps: 1000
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
  total_timesteps: 2500000
  seed: 1
  eval_every: 40000
  eval_episodes: 32
  best_by: task
  checkpoint_every: 100000
  torch_threads: 1
  physics_threads: 1
  progress_bar: false
  init_from: null
