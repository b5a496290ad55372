env:
  num_envs: 64
  control_hz: 30.0
  sim_substeps: 8
  episode_steps: 300
  default_pose_prob: 0.0
  reset_max_dof_vel: 20.0
  early_termination: auto
  termination_grace_steps: 5
  fall_contact_bodies: null
  num_amp_obs_steps: 2
  action_nan: reject
task:
  name: style
  speed_min: 1.0
  speed_max: 5.0
  resample_steps_min: 150
  resample_steps_max: 300
  target_distance_max: 10.0
  location_speed: 1.0
  strike_body: right_hand
  hit_radius: 0.2
  hit_speed: 1.5
  near_distance: 1.375
  terrain_seed: 0
  course_speed: 2.0
  observe_ceiling: true
motion:
  clips:
  - /work/shared/fixtures/deepmimic/motions/humanoid3d_walk.txt
  weights: null
ppo:
  hidden:
  - 1024
  - 512
  log_std: -2.9
  learn_std: false
  gamma: 0.99
  lam: 0.95
  clip: 0.2
  epochs: 2
  minibatch_size: 512
  policy_lr: 5.0e-05
  value_lr: 0.0005
  value_loss_weight: 1.0
  bound_loss_weight: 10.0
  max_grad_norm: 1.0
  normalize_advantages: true
amp:
  loss: lsgan
  hidden:
  - 1024
  - 512
  learning_rate: 1.0e-05
  updates_per_iteration: 4
  batch_size: 256
  grad_penalty: 10.0
  logit_reg: 0.05
  weight_decay: 0.0001
  replay_size: 200000
  replay_keep_prob: 0.01
  style_reward_scale: 1.0
  task_reward_weight: null
  overpower_accuracy: 0.99
train:
  seed: 0
  steps_per_iteration: 64
  max_samples: 2000000
  checkpoint_every: 25
  torch_threads: 2
