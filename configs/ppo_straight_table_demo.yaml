# PPO on earthworm_gym/Straight-v0 started from the fastest open-loop gait known: each seed's
# network first fitted to the straight table (agents/data/optimized_gaits/straight_table.json,
# 149.89 mm/s; its head and tail segments time their left and right actuators apart) made a
# rule of the observation (agents.clone_gait --gait: the table's row of the phase whose
# limit-cycle actuator lengths and rates are nearest), then trained by PPO with white noise
# at a small learning rate. Shipped: earthworm_gym/pretrained/straight/from_table/.
# python -m agents.clone_gait configs/ppo_straight_table_demo.yaml --seed 0 --out runs/straight_table_bc/s0 --gait agents/data/optimized_gaits/straight_table.json
# python -m agents.train configs/ppo_straight_table_demo.yaml --seed 0 --out runs/straight_table_demo/s0   # 1M steps
env:
  id: earthworm_gym/Straight-v0
  num_envs: 64
  max_episode_steps: 200  # 20 s episodes at dt = 0.1 s
  kwargs:
    dt: 0.1
    gait_clock_period: null
    ctrl_cost_weight: 0.001
    lateral_cost_weight: 0.1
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
  log_std_init: -1.0      # the cloned network's exploration (std 0.37 in action units)
  activation: tanh
  noise_beta: 0.0         # white noise
normalize:
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
train:
  total_timesteps: 1000000
  seed: 0
  eval_every: 20000
  eval_episodes: 8
  checkpoint_every: 100000
  torch_threads: 1
  physics_threads: 1
  progress_bar: false
  init_from: runs/straight_table_bc/s{seed}/model.zip
