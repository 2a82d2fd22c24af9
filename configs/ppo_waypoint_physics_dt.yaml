# PPO on earthworm_gym/Waypoint-v0 with the physics step randomised per episode (issue 23,
# item 2: a policy that does not live on the integration error of one step).
# python -m agents.train configs/ppo_waypoint_physics_dt.yaml --seed S
# The same as ppo_waypoint.yaml but for randomize_physics_dt (training and its evaluations).
env:
  id: earthworm_gym/Waypoint-v0
  num_envs: 32            # robots stepped in one Numba call
  max_episode_steps: 600  # 60 s episodes at dt = 0.1 s
  kwargs:
    dt: 0.1
    gait_clock_period: null
    ctrl_cost_weight: 0.001
    randomize_friction: [0.9, 1.1]  # each xi times U(0.9, 1.1) per episode: a policy robust to
    randomize_mass: [0.9, 1.1]      # small model changes (and to the physics step, see README);
                                    # the mass factor alone leaves the motion unchanged (README)
    randomize_physics_dt: [0.25, 1.0]  # physics step 0.25-1 x params.physics_dt per episode:
                                       # the nominal step to the quarter step the check uses
    n_waypoints: 3
    reach_radius: 0.05
    reach_bonus: 1.0
robot:
  config: null            # the package's default robot (configs/robot.yaml is a copy to edit)
  overrides: {}
ppo:
  learning_rate: 0.0003
  lr_schedule: linear     # decays to 0 over total_timesteps (rl-zoo's lin_3e-4)
  n_steps: 128
  batch_size: 1024
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  net_arch: [64, 64]
  log_std_init: -0.5
  activation: tanh
normalize:
  norm_obs: true
  norm_reward: true
  clip_obs: 10.0
train:
  total_timesteps: 2500000
  seed: 1
  eval_every: 40000
  eval_episodes: 32       # one episode on each of 32 robots, the same every evaluation (seeds seed + 10000 + i)
  best_by: task           # best_model.zip: highest success rate, then shortest episodes
  checkpoint_every: 100000
  torch_threads: 1
  physics_threads: 1      # Numba threads for the physics (null: all cores); 1 is faster when
                          # the 2 cores are shared with PPO and other jobs, and results do not depend on it
  progress_bar: false
