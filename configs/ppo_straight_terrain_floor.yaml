# ppo_straight_terrain_residual.yaml with the floor observed: the friction factor under each
# plate (observe_floor, a privileged sensor), and a correction that can reverse a stroke
# (scale 2: any action), with less initial noise. What a model-predictive oracle that knows
# the floor gains on these floors (benchmarks/terrain_oracle.py: 1.8 %, 4 % on stripes) is
# information a policy without the floor does not have; this asks whether PPO finds it
# when it has it. An experiment, not shipped (docs/results.md, "With the floor observed,
# PPO still stays below the gait").
# python -m agents.train configs/ppo_straight_terrain_floor.yaml --seed 0
env:
  id: earthworm_gym/StraightTerrain-v0
  num_envs: 64            # robots stepped in one Numba call
  max_episode_steps: 200  # 20 s episodes at dt = 0.1 s
  kwargs:
    dt: 0.1
    gait_clock_period: 0.8  # the phase of the square wave the controller plays, observed
    ctrl_cost_weight: 0.001
    lateral_cost_weight: 0.1
    observe_floor: true     # the friction factor under each plate, head first (7 columns)
  residual:
    controller: straight_gait
    scale: 2.0            # any action: a correction can reverse a stroke, as the oracle does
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
  log_std_init: -1.5      # noise std 0.22, 0.45 on the actions after the scale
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
  total_timesteps: 2000000
  seed: 0
  eval_every: 20000
  eval_episodes: 16
  checkpoint_every: 100000
  torch_threads: 1
  physics_threads: 1      # Numba threads for the physics (null: all cores); 1 is faster when
                          # the 2 cores are shared with PPO and other jobs, and results do not depend on it
  progress_bar: false
