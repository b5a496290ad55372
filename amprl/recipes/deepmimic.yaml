# The authors' single-clip AMP recipe, in amprl's units (read in xbpeng/DeepMimic @ 1f915c52:
# args/train_amp_humanoid3d_walk_args.txt, data/agents/ct_agent_humanoid_amp.txt, learning/amp_agent.py,
# learning/tf_agent.py, learning/ppo_agent.py, DeepMimicCore/scenes/RLSceneSimChar.cpp).
#   amprl train --config deepmimic --motion CLIP.txt
# Kept from amprl, not the authors': the policy's Adam at 5e-5 (their SGD-momentum 2e-6 needs 1e8+ samples,
# beyond a CPU budget) and its fixed action log-std; their exploration anneal (the share of noisy actions,
# 1 -> 0.2 over 200M samples) has no counterpart here.
env:
  # time_lim_min/max 0.5 s, time_end_lim_min/max 20 s, anneal_samples 32M, cAnnealer pow 4
  # (RLSceneSimChar::UpdateTimerParams): 0.5 s + 19.5 s x (samples / 32M)^4, at 30 Hz
  episode_steps: 600
  episode_steps_start: 15
  episode_anneal_samples: 32000000
  episode_anneal_power: 4.0
  # The root's rotation and velocities in world axes, in the policy's observation (RecordWorldRootRot true in
  # data/controllers/humanoid3d_rot_ctrl.txt, which every single-clip AMP args file uses; DeepMimicCore/sim/
  # CtController.cpp) and in D's input (enable_amp_obs_local_root false, its default: DeepMimicCore/scenes/
  # SceneImitateAMP.cpp RecordAMPObsPose/Vel): the policy sees, and D judges, which way it faces and moves
  world_root: true
ppo:
  gamma: 0.95             # "Discount": 0.95
  lam: 0.95               # "TDLambda": 0.95
  epochs: 1               # "Epochs": 1
  minibatch_size: 256     # "MiniBatchSize": 256
  value_lr: 5.0e-4        # "CriticStepsize": 5e-4 (Adam here, momentum SGD there)
amp:
  # The authors' D loss is 0.5 * (0.5 E(d_ref - 1)^2 + 0.5 E(d_pol + 1)^2) + 10 * 0.5 E|grad|^2
  # + 0.05 * l2_loss(W_last) + 5e-4 * l2_loss(W) (l2_loss = sum w^2 / 2): a quarter of ours at the values
  # below, so that the same SGD steps (DiscStepsize 1e-5, momentum 0.9) are these (tests/unit/test_recipes.py)
  momentum: 0.9           # (D's optimiser is SGD with momentum, as theirs)
  learning_rate: 2.5e-6   # 1e-5 / 4
  grad_penalty: 40.0      # DiscGradPenalty 10, x 0.5 there, x 0.5 here: 4 x 10
  logit_reg: 0.1          # DiscLogitRegWeight 0.05 on l2_loss: 4 x 0.05 / 2
  weight_decay: 1.0e-3    # DiscWeightDecay 5e-4 on l2_loss: 4 x 5e-4 / 2
  batch_size: 256         # DiscBatchSize 256 expert + 256 agent
  steps_per_batch: 2.0    # DiscStepsPerBatch 2: ceil(2 x 4096 / 256) = 32 D steps per 4,096-sample iteration
  replay_size: 100000     # DiscBufferSize 100k, every sample kept until full, then random replacement
  replay_keep_prob: 1.0
  current_batch_fraction: 0.0  # the authors' D samples only its buffer
  style_reward_scale: 2.0 # RewardScale 2 (amp_agent._calc_style_reward)
