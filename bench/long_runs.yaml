# The long learning runs, per core, in order (bench/long_runs.py: status | start | stop). Each entry is one
# bench/learning_suite.py invocation (--jobs 1 --cores N are added); its curves go to --out, committed as they
# come. Core 0 takes the learning issue's measurements in its order, core 1 the dog's (after a learning seed that
# decides the default the dog trains with). A runner skips a suite another live runner has claimed (RUNS/claims/),
# so an entry moved between cores is never run twice at once.
cores:
  0:
    # (every entry of the recipe names env.world_root: the recipe sets it since 2026-12-23, and a runner still on
    # older frozen code refuses the key instead of running the other variant into the wrong folder)
    - name: walk 3M, the authors' recipe, 3 seeds
      args: [--samples, "3000000", --points, "3", --clips, walk, --seeds, "0", "1", "2", --config, deepmimic,
             --set, env.world_root=false, --out, bench/results/recipe-3M-deepmimic]
    - name: walk 3M, the authors' recipe without its time-limit curriculum (10 s from the start), seeds 0 and 1
      args: [--samples, "3000000", --points, "3", --clips, walk, --seeds, "0", "1", --config, deepmimic,
             --set, env.world_root=false, --set, env.episode_steps_start=null, --set, env.episode_steps=300,
             --out, bench/results/recipe-3M-deepmimic-no-curriculum]
    - name: walk 3M, the authors' recipe with the root in world axes (env.world_root), seeds 0 and 1
      args: [--samples, "3000000", --points, "3", --clips, walk, --seeds, "0", "1", --config, deepmimic,
             --set, env.world_root=true, --out, bench/results/recipe-3M-deepmimic-world-root]
    - name: walk 3M, the authors' recipe with the root in world axes and without its curriculum, seeds 0 and 1
      args: [--samples, "3000000", --points, "3", --clips, walk, --seeds, "0", "1", --config, deepmimic,
             --set, env.world_root=true, --set, env.episode_steps_start=null, --set, env.episode_steps=300,
             --out, bench/results/recipe-3M-deepmimic-world-root-no-curriculum]
    - name: spinkick 3M, the candidate default (the recipe, the root in world axes, no curriculum), seeds 0 and 1
      args: [--samples, "3000000", --points, "3", --clips, spinkick, --seeds, "0", "1", --config, deepmimic,
             --set, env.world_root=true, --set, env.episode_steps_start=null, --set, env.episode_steps=300,
             --out, bench/results/recipe-3M-deepmimic-world-root-no-curriculum]
    - name: dog pace 5M under the candidate default (the recipe, the root in world axes, no curriculum), seed 0
      args: [--samples, "5000000", --points, "5", --clips, pace, --seeds, "0", --config, deepmimic,
             --set, env.world_root=true, --set, env.episode_steps_start=null, --set, env.episode_steps=300,
             --out, bench/results/dog-5M-candidate]
    - name: spinkick 3M, the authors' recipe with the root in world axes, 3 seeds
      args: [--samples, "3000000", --points, "3", --clips, spinkick, --seeds, "0", "1", "2", --config, deepmimic,
             --set, env.world_root=true, --out, bench/results/recipe-3M-deepmimic-world-root]
    - name: walk 3M, BCE beside LSGAN, seed 0
      args: [--samples, "3000000", --points, "3", --clips, walk, --seeds, "0", --set, amp.loss=bce,
             --out, bench/results/bce-3M]
    - name: tracking backflip 5M (the ceiling), the root in world axes as the authors' tracker
      args: [--samples, "5000000", --points, "5", --clips, backflip, --seeds, "0", --set, task.name=track,
             --set, env.world_root=true, --out, bench/results/track-5M-world-root]
  1:
    - name: walk 3M, the authors' recipe without its time-limit curriculum (10 s from the start), seed 2
      args: [--samples, "3000000", --points, "3", --clips, walk, --seeds, "2", --config, deepmimic,
             --set, env.world_root=false, --set, env.episode_steps_start=null, --set, env.episode_steps=300,
             --out, bench/results/recipe-3M-deepmimic-no-curriculum]
    - name: walk 3M, the authors' recipe with the root in world axes (env.world_root), seed 2
      args: [--samples, "3000000", --points, "3", --clips, walk, --seeds, "2", --config, deepmimic,
             --set, env.world_root=true, --out, bench/results/recipe-3M-deepmimic-world-root]
    - name: spinkick 3M, the defaults, 3 seeds (moved to core 1 on 2026-12-24, so that the spinkick comparison decides before the dog trains on)
      args: [--samples, "3000000", --points, "3", --clips, spinkick, --seeds, "0", "1", "2",
             --out, bench/results/recipe-3M-defaults]
    - name: walk 3M, the authors' recipe with the root in world axes and without its curriculum, seed 2
      args: [--samples, "3000000", --points, "3", --clips, walk, --seeds, "2", --config, deepmimic,
             --set, env.world_root=true, --set, env.episode_steps_start=null, --set, env.episode_steps=300,
             --out, bench/results/recipe-3M-deepmimic-world-root-no-curriculum]
    - name: spinkick 3M, the candidate default (the recipe, the root in world axes, no curriculum), seed 2
      args: [--samples, "3000000", --points, "3", --clips, spinkick, --seeds, "2", --config, deepmimic,
             --set, env.world_root=true, --set, env.episode_steps_start=null, --set, env.episode_steps=300,
             --out, bench/results/recipe-3M-deepmimic-world-root-no-curriculum]
    - name: dog trot 5M under the candidate default (the recipe, the root in world axes, no curriculum), seed 0
      args: [--samples, "5000000", --points, "5", --clips, trot, --seeds, "0", --config, deepmimic,
             --set, env.world_root=true, --set, env.episode_steps_start=null, --set, env.episode_steps=300,
             --out, bench/results/dog-5M-candidate]
    # (since 2026-12-24 the candidate is the defaults, key for key; the flags stay so that a runner still on older
    # frozen code runs the same thing; bench/results/dog-5M holds trot and pace seed 0 under the earlier defaults)
    - name: dog trot and pace 5M under the candidate default (now the defaults), seeds 1 and 2
      args: [--samples, "5000000", --points, "5", --clips, trot, pace, --seeds, "1", "2", --config, deepmimic,
             --set, env.world_root=true, --set, env.episode_steps_start=null, --set, env.episode_steps=300,
             --out, bench/results/dog-5M-candidate]
    - name: dog canter 5M under the candidate default (now the defaults), seed 0
      args: [--samples, "5000000", --points, "5", --clips, canter, --seeds, "0", --config, deepmimic,
             --set, env.world_root=true, --set, env.episode_steps_start=null, --set, env.episode_steps=300,
             --out, bench/results/dog-5M-candidate]
    - name: dog spin 5M under the candidate default with the root in the heading frame (the authors' spin), seed 0
      args: [--samples, "5000000", --points, "5", --clips, spin, --seeds, "0", --config, deepmimic,
             --set, env.world_root=false, --set, env.episode_steps_start=null, --set, env.episode_steps=300,
             --out, bench/results/dog-5M-candidate-spin-heading]
    - name: dog trot tracking ceiling 5M
      args: [--samples, "5000000", --points, "5", --clips, trot, --seeds, "0", --set, task.name=track,
             --set, env.world_root=true, --out, bench/results/dog-track-5M]
