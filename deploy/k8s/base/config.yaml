# Config overrides of this deployment's run (sections as in `amprl train --config`).
# Empty sections mean the defaults: the style task on builtin:walk.
train:
  max_samples: 100000000
cluster:
  actors: 4
