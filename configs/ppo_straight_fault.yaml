# PPO on earthworm_gym/StraightFault-v0 (failing actuators: in 4 episodes of 5 one actuator
# stuck or slowed, drawn per episode) as a residual on the heading-feedback baseline: the
# learner's action is a correction of at most env.residual.scale on the actions of
# HeadingFeedbackController (the 0.8 s square wave steered back onto the goal line, its gain
# and look-ahead tuned on the fault distribution; agents/residual.py), so that it starts
# where the baseline is and learns what steering alone cannot: how to move with a stuck or
# slowed actuator. Trained from scratch (the policy's mean starts near 0: the baseline);
# pink exploration noise. The shipped StraightFault-v0 policy (the median of seeds 0-4).
# ppo_straight_fault_finetune.yaml, the Straight policy fine-tuned without the controller,
# lost to the baseline (docs/results.md, "Failing actuators").
# python -m agents.train configs/ppo_straight_fault.yaml --seed 0
env:
  id: earthworm_gym/StraightFault-v0
  num_envs: 64            # robots stepped in one Numba call
  max_episode_steps: 200  # 20 s episodes at dt = 0.1 s
  kwargs:
    dt: 0.1
    gait_clock_period: 0.8  # the phase of the square wave the controller plays, observed
    ctrl_cost_weight: 0.001
    lateral_cost_weight: 0.1
  residual:
    controller: heading_feedback
    scale: 0.5            # the largest correction of an action (actions span [-1, 1])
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
  log_std_init: -1.0      # noise std 0.37, 0.18 on the actions after the scale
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
  init_from: null
