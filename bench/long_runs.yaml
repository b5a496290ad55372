# The long learning runs, per core, in order (bench/long_runs.py: status | start | stop). Each entry is one
# bench/learning_suite.py invocation (--jobs 1 --cores N are added); its curves go to --out, committed as they come.
# The dog goes first on both cores (2026-12-24: its trot seeds 1 and 2 decide whether seed 0's rise at 3M is a draw),
# then their pace, then single runs that fill what is left of a session (BCE walk 3M, the dog's trot tracking 5M);
# started with --deadline, a runner takes the first entry that fits. A runner skips a suite another live runner has
# claimed (RUNS/claims/), so an entry moved between cores is never run twice at once.
cores:
  0:
  - name: dog trot 5M under the defaults, seed 1
    args: [--samples, '5000000', --points, '5', --clips, trot, --seeds, '1', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate]
  # (the authors halve the actor's step for the dog, ct_agent_dog_amp.txt ActorStepsize 1e-6 against the humanoid's
  # 2e-6; trot seeds 1 and 2 under the defaults fell in 0 % and 66 % of episodes at 2M, 2026-12-24)
  - name: dog trot 3M, the policy's step halved (ppo.policy_lr 2.5e-5), seed 1
    args: [--samples, '3000000', --points, '3', --clips, trot, --seeds, '1', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --set, ppo.policy_lr=2.5e-5, --out, bench/results/dog-3M-policy-lr2.5e-5]
  - name: dog pace 5M under the defaults, seed 1
    args: [--samples, '5000000', --points, '5', --clips, pace, --seeds, '1', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate]
  - name: walk 3M, BCE beside LSGAN, seed 0
    args: [--samples, '3000000', --points, '3', --clips, walk, --seeds, '0', --set, amp.loss=bce, --out, bench/results/bce-3M]
  - name: dog trot 5M under the defaults, seed 0
    args: [--samples, '5000000', --points, '5', --clips, trot, --seeds, '0', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate]
  - name: dog canter 5M under the defaults, seed 0
    args: [--samples, '5000000', --points, '5', --clips, canter, --seeds, '0', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate]
  - name: spinkick 3M, the authors' recipe with the root in world axes, 3 seeds
    args: [--samples, '3000000', --points, '3', --clips, spinkick, --seeds, '0', '1', '2', --config, deepmimic, --set,
      env.world_root=true, --out, bench/results/recipe-3M-deepmimic-world-root]
  - name: tracking backflip 5M (the ceiling), the root in world axes as the authors' tracker
    rate: 1400
    args: [--samples, '5000000', --points, '5', --clips, backflip, --seeds, '0', --set, task.name=track, --set, env.world_root=true,
      --out, bench/results/track-5M-world-root]
  1:
  - name: dog trot 5M under the defaults, seed 2
    args: [--samples, '5000000', --points, '5', --clips, trot, --seeds, '2', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate]
  - name: dog trot 3M, the policy's step halved (ppo.policy_lr 2.5e-5), seed 2
    args: [--samples, '3000000', --points, '3', --clips, trot, --seeds, '2', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --set, ppo.policy_lr=2.5e-5, --out, bench/results/dog-3M-policy-lr2.5e-5]
  - name: dog pace 5M under the defaults, seed 2
    args: [--samples, '5000000', --points, '5', --clips, pace, --seeds, '2', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate]
  - name: dog trot tracking ceiling 5M
    # (rate: no D to train: its update and reference sampling, ~37 % of an AMP run's time, py-spy 2026-12-24)
    rate: 1400
    args: [--samples, '5000000', --points, '5', --clips, trot, --seeds, '0', --set, task.name=track, --set, env.world_root=true,
      --out, bench/results/dog-track-5M]
  - name: dog pace 5M under the defaults, seed 0
    args: [--samples, '5000000', --points, '5', --clips, pace, --seeds, '0', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate]
  - name: dog spin 5M under the candidate default with the root in the heading frame (the authors' spin), seed 0
    args: [--samples, '5000000', --points, '5', --clips, spin, --seeds, '0', --config, deepmimic, --set, env.world_root=false,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate-spin-heading]
