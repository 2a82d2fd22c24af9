# PPO on earthworm_gym/Command-v0 as a residual on CommandController (agents/residual.py):
# the learner's action corrects the controller's by at most env.residual.scale. An
# experiment beside configs/ppo_command.yaml (docs/results.md, "Command following"): small
# corrections (scale 0.25), little exploration (log std -2: 0.03 on the actions after the
# scale), a smaller step (1e-4) and the task's tracking sigmas; 3M steps, 9 min a seed.
# It keeps the controller's level and gains 1-2 % on it. A first version (scale 0.5, log
# std -1, learning rate 3e-4, sigmas 5e-4 and 1e-3; git history) fell from the
# controller's tracking reward and did not recover.
# python -m agents.train configs/ppo_command_residual.yaml --seed 0
env:
  id: earthworm_gym/Command-v0
  num_envs: 64            # robots stepped in one Numba call
  max_episode_steps: 600  # 60 s episodes at dt = 0.1 s, about 12 commands
  kwargs:
    dt: 0.1
    gait_clock_period: null
    ctrl_cost_weight: 0.001          # the action-rate cost
    mean_command_interval: 5.0
    speed_sigma: 0.002                # (m/s)^2: 45 mm/s of error gives exp(-1)
    yaw_rate_sigma: 0.004             # (rad/s)^2: 3.6 deg/s gives exp(-1)
    energy_cost_weight: 10.0
  residual:
    controller: command_controller
    scale: 0.25           # the largest correction of an action (actions span [-1, 1])
robot:
  config: null            # the package's default robot (configs/robot.yaml is a copy to edit)
  overrides: {}
ppo:
  learning_rate: 0.0001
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
  log_std_init: -2.0
  activation: tanh
  # exploration noise coloured in time (earthworm_gym/integrations/colored_noise.py): pink noise, power ~ 1/f,
  # explores holding an actuator target over several steps, which white noise at 0.1 s
  # does not (earthworm_gym/pretrained/straight/TRAINING.md); sequences of 1000 steps (100 s)
  noise_beta: 1.0
  noise_steps: 1000
normalize:
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
train:
  total_timesteps: 3000000
  seed: 0
  eval_every: 20000
  eval_episodes: 8
  checkpoint_every: 100000
  torch_threads: 1
  physics_threads: 1      # Numba threads for the physics (null: all cores); 1 is faster when
                          # the 2 cores are shared with PPO and other jobs, and results do not depend on it
  progress_bar: false
