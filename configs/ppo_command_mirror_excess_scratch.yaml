# The mirror-symmetric chain's run 1 (configs/ppo_command_mirror.yaml) from scratch with the
# energy cost charged only above the friction floor (energy_cost: excess) at weight 50, five
# times the weight the whole dissipation had: whether a learner that meets the charge for
# plates sliding backward from its first step finds the frontier's low-slip gaits, which a
# fine-tune of converged gaits does not (configs/ppo_command_mirror_excess.yaml). Then
# ppo_command_mirror_excess_scratch_sharp.yaml and _sharp2.yaml narrow the tracking sigmas.
# python -m agents.train configs/ppo_command_mirror_excess_scratch.yaml --seed 0 --out runs/command_mirror_excess_scratch/s0   # 6M + 4M steps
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
    energy_cost_weight: 50.0
    energy_cost: excess               # charge only the work above xi_min M g per metre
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
