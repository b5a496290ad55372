# The sweep the RayJob runs (amprl sweep; README: sweeps). Trials are embedded runs of 1.46M samples.
name: walk-disc-lr
samples: 1462272
metric: pose_error_m
base:
  motion.clips: ["builtin:walk"]
grid:
  amp.learning_rate: [1.0e-5, 3.0e-5, 1.0e-4]
  amp.grad_penalty: [5.0, 10.0]
repeats: 2
cpus_per_trial: 1
eval_episodes: 16
