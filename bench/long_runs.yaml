# The long learning runs, per core, in order (bench/long_runs.py: status | start | stop). Each entry is one
# bench/learning_suite.py invocation (--jobs 1 --cores N are added); its curves go to --out, committed as they come.
# Started with --deadline, a runner takes the first entry that fits before it, so a long entry waits for a session
# with room and a short one fills what is left. A runner skips a suite another live runner has claimed
# (RUNS/claims/), so an entry moved between cores is never run twice at once. Order (2026-12-24, ~1,250-1,600
# samples/s per core with two runs on a Zen 5): core 0 the 10M curves under the defaults (issue 30: walk and
# spinkick over 3 seeds, backflip once; each needs about 2 h of a session), core 1 the dog's remaining gaits (issue
# 32: spin and canter once, the trot tracking ceiling), fillers after them.
# "0,1": the same 10M humanoid runs, each on both cores (two torch threads, no overlap: --threads 2), for a machine
# whose one core cannot finish one in a session: on an AVX2 machine without bf16 (2026-12-24, AMD EPYC family 25) the
# humanoid made ~930 samples/s per core (10M: ~3 h), and two threads give ~1.35× one (docs/performance.md: 10M in
# ~2.3 h). Start it alone, with the two cores free: `start --core 0,1 --deadline HH:MM --rate 1200`.
cores:
  0:
  - name: dog pace 5M under the defaults, seed 1
    args: [--samples, '5000000', --points, '5', --clips, pace, --seeds, '1', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate]
  - name: dog trot 5M under the defaults, seed 0
    args: [--samples, '5000000', --points, '5', --clips, trot, --seeds, '0', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate]
  - name: walk 10M under the defaults, seed 0
    args: [--samples, '10000000', --points, '10', --clips, walk, --seeds, '0', --out, bench/results/defaults-10M]
  # (2026-12-25: spinkick's first 10M curve ahead of a second walk seed; the canter moved to core 1)
  - name: spinkick 10M under the defaults, seed 0
    args: [--samples, '10000000', --points, '10', --clips, spinkick, --seeds, '0', --out, bench/results/defaults-10M]
  - name: walk 10M under the defaults, seed 1
    args: [--samples, '10000000', --points, '10', --clips, walk, --seeds, '1', --out, bench/results/defaults-10M]
  - name: spinkick 10M under the defaults, seed 1
    args: [--samples, '10000000', --points, '10', --clips, spinkick, --seeds, '1', --out, bench/results/defaults-10M]
  - name: walk 3M, BCE beside LSGAN, seed 0
    args: [--samples, '3000000', --points, '3', --clips, walk, --seeds, '0', --set, amp.loss=bce, --out, bench/results/bce-3M]
  # (a tracking run trains D beside the tracker, its reward unused, as a diagnostic: under the defaults' 32 D steps it
  # costs what an AMP run does; bench/phases.py with task.name=track, 2026-12-24)
  - name: tracking spinkick 5M (the ceiling; the first run stopped at 4M, 2026-12-21), the root in world axes
    args: [--samples, '5000000', --points, '5', --clips, spinkick, --seeds, '0', --set, task.name=track, --set, env.world_root=true,
      --out, bench/results/track-5M-world-root]
  - name: tracking backflip 5M (the ceiling; D 8 steps, as its first 2M), the root in world axes as the authors' tracker
    args: [--samples, '5000000', --points, '5', --clips, backflip, --seeds, '0', --set, task.name=track, --set, env.world_root=true,
      --set, amp.updates_per_iteration=8, --out, bench/results/track-5M-world-root]
  - name: walk 3M, BCE beside LSGAN, seed 1 (a filler, ~1 h on one core)
    args: [--samples, '3000000', --points, '3', --clips, walk, --seeds, '1', --set, amp.loss=bce, --out, bench/results/bce-3M]
  # (a slow machine's share, e.g. an AMD EPYC family 23 at ~300 dog samples/s per core, 2026-12-24: the first 2M of
  # the 5M curve, the same seed and flags, so its points are that curve's first two; a later 5M run replaces it)
  - name: dog spin, the first 2M of the 5M curve (heading frame), seed 0
    args: [--samples, '2000000', --points, '2', --clips, spin, --seeds, '0', --config, deepmimic, --set, env.world_root=false,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate-spin-heading]
  # (a Zen 1's share, 2026-12-25: the first 4M of the backflip tracking ceiling. D is only a diagnostic in a tracking
  # run (its reward unused, style termination off), so it takes 8 steps, not 32: ~505 samples/s per core there
  # against ~550 with no D at all, two runs at once; the later 5M run replaces these points)
  - name: tracking backflip, the first 4M of the 5M ceiling (D 8 steps, a diagnostic), the root in world axes
    rate: 505
    args: [--samples, '4000000', --points, '4', --clips, backflip, --seeds, '0', --set, task.name=track, --set, env.world_root=true,
      --set, amp.updates_per_iteration=8, --out, bench/results/track-5M-world-root]
  1:
  - name: dog pace 5M under the defaults, seed 2
    args: [--samples, '5000000', --points, '5', --clips, pace, --seeds, '2', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate]
  - name: dog pace 5M under the defaults, seed 0
    args: [--samples, '5000000', --points, '5', --clips, pace, --seeds, '0', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate]
  # (the authors' spin runs with the root in the heading frame: train_amp_dog3d_spin_args.txt, 2026-12-23)
  - name: dog spin 5M under the candidate default with the root in the heading frame (the authors' spin), seed 0
    args: [--samples, '5000000', --points, '5', --clips, spin, --seeds, '0', --config, deepmimic, --set, env.world_root=false,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate-spin-heading]
  # (D 8 steps, as the first 2M share's: D is only a diagnostic in a tracking run, so its 1M point is this curve's)
  - name: dog trot tracking ceiling 5M (D 8 steps, a diagnostic)
    args: [--samples, '5000000', --points, '5', --clips, trot, --seeds, '0', --set, task.name=track, --set, env.world_root=true,
      --set, amp.updates_per_iteration=8, --out, bench/results/dog-track-5M]
  # (moved from core 0, 2026-12-25)
  - name: dog canter 5M under the defaults, seed 0
    args: [--samples, '5000000', --points, '5', --clips, canter, --seeds, '0', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate]
  - name: walk 3M, BCE beside LSGAN, seed 0
    args: [--samples, '3000000', --points, '3', --clips, walk, --seeds, '0', --set, amp.loss=bce, --out, bench/results/bce-3M]
  - name: walk 10M under the defaults, seed 2
    args: [--samples, '10000000', --points, '10', --clips, walk, --seeds, '2', --out, bench/results/defaults-10M]
  - name: spinkick 10M under the defaults, seed 2
    args: [--samples, '10000000', --points, '10', --clips, spinkick, --seeds, '2', --out, bench/results/defaults-10M]
  - name: backflip 10M under the defaults, seed 0
    args: [--samples, '10000000', --points, '10', --clips, backflip, --seeds, '0', --out, bench/results/defaults-10M]
  # (a slow machine's share: the first 2M of the canter 5M curve, the same seed and flags)
  - name: dog canter, the first 2M of the 5M curve, seed 0
    args: [--samples, '2000000', --points, '2', --clips, canter, --seeds, '0', --config, deepmimic, --set, env.world_root=true,
      --set, env.episode_steps_start=null, --set, env.episode_steps=300, --out, bench/results/dog-5M-candidate]
  # (a Zen 1's share, 2026-12-25: the first 2M of the dog's trot tracking ceiling, D 8 steps as a diagnostic: ~300
  # samples/s there, two runs at once)
  - name: dog trot tracking ceiling, the first 2M of the 5M curve (D 8 steps, a diagnostic)
    rate: 300
    args: [--samples, '2000000', --points, '2', --clips, trot, --seeds, '0', --set, task.name=track, --set, env.world_root=true,
      --set, amp.updates_per_iteration=8, --out, bench/results/dog-track-5M]
  "0,1":
  - name: walk 10M under the defaults, seed 0
    args: [--samples, '10000000', --points, '10', --clips, walk, --seeds, '0', --out, bench/results/defaults-10M]
  - name: spinkick 10M under the defaults, seed 0
    args: [--samples, '10000000', --points, '10', --clips, spinkick, --seeds, '0', --out, bench/results/defaults-10M]
  - name: walk 10M under the defaults, seed 1
    args: [--samples, '10000000', --points, '10', --clips, walk, --seeds, '1', --out, bench/results/defaults-10M]
  - name: spinkick 10M under the defaults, seed 1
    args: [--samples, '10000000', --points, '10', --clips, spinkick, --seeds, '1', --out, bench/results/defaults-10M]
  - name: walk 10M under the defaults, seed 2
    args: [--samples, '10000000', --points, '10', --clips, walk, --seeds, '2', --out, bench/results/defaults-10M]
  - name: spinkick 10M under the defaults, seed 2
    args: [--samples, '10000000', --points, '10', --clips, spinkick, --seeds, '2', --out, bench/results/defaults-10M]
  - name: backflip 10M under the defaults, seed 0
    args: [--samples, '10000000', --points, '10', --clips, backflip, --seeds, '0', --out, bench/results/defaults-10M]
