# PPO on earthworm_gym/StraightFault-v0: crawl fast along the initial heading with failing
# actuators (in 4 episodes of 5 one actuator stuck or slowed, drawn per episode).
# Each seed starts from the shipped Straight policy of the same seed (train.init_from:
# the flat gait, its weights and normalisation statistics) and learns to hold the line
# with feedback. Pink exploration noise: steering needs one side's strokes shortened for
# seconds, which white noise at 0.1 s averages out (the same recipe with white noise and a
# learning rate of 1e-4 for 2M steps lost to the feedback baseline, and so did this one,
# over five seeds: docs/results.md, "Failing actuators"; the shipped recipe is the residual
# one, ppo_straight_fault.yaml).
# python -m agents.train configs/ppo_straight_fault_finetune.yaml --seed 0
env:
  id: earthworm_gym/StraightFault-v0
  num_envs: 64            # robots stepped in one Numba call
  max_episode_steps: 200  # 20 s episodes at dt = 0.1 s
  kwargs:
    dt: 0.1
    gait_clock_period: null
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
  # exploration noise coloured in time (earthworm_gym/integrations/colored_noise.py): pink
  # noise, power ~ 1/f, sequences of 1000 steps (100 s)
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
  eval_episodes: 16      # fixed episodes: 4 in 5 with a fault
  checkpoint_every: 100000
  torch_threads: 1
  physics_threads: 1      # Numba threads for the physics (null: all cores); 1 is faster when
                          # the 2 cores are shared with PPO and other jobs, and results do not depend on it
  progress_bar: false
  init_from: earthworm_gym/pretrained/straight/seeds/s{seed}/model.zip
