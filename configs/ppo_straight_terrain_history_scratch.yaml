# PPO on earthworm_gym/StraightTerrain-v0 from scratch (ppo_straight_terrain.yaml) with an
# observation history of 4 frames (0.4 s) and three times the budget (4.5M + 1.5M steps),
# to convergence (issue 23, item 4). docs/results.md, "Robustness to terrain".
# python -m agents.train configs/ppo_straight_terrain_history_scratch.yaml --seed 0
env:
  id: earthworm_gym/StraightTerrain-v0
  num_envs: 64            # robots stepped in one Numba call
  max_episode_steps: 200  # 20 s episodes at dt = 0.1 s
  kwargs:
    dt: 0.1
    gait_clock_period: null
    observation_history: 4  # the last 4 frames, oldest first
    ctrl_cost_weight: 0.001
    lateral_cost_weight: 0.1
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
finetune:                 # second stage, from the first stage's best model
  total_timesteps: 1500000
  learning_rate: 0.0001
  lr_schedule: linear     # from 1e-4 to 0 over this stage
  noise_beta: 0.0         # white noise again, for the fine detail of the gait
normalize:
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
train:
  total_timesteps: 4500000
  seed: 1
  eval_every: 20000
  eval_episodes: 8
  checkpoint_every: 100000
  torch_threads: 1
  physics_threads: 1      # Numba threads for the physics (null: all cores); 1 is faster when
                          # the 2 cores are shared with PPO and other jobs, and results do not depend on it
  progress_bar: false
