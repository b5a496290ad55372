# Alerts on an amprl run (tests: tests/prometheus/amprl.rules.test.yml, `promtool test rules`).
groups:
  - name: amprl
    rules:
      # AMP's style reward is shaped by D's confidence margin alone once D separates reference and
      # policy samples perfectly: accuracy above 0.99 on both for 10 minutes (the trainer's
      # amp.overpower_accuracy threshold) means the policy is no longer being pulled toward the clips.
      - alert: AmprlDiscriminatorOverpowering
        expr: |
          min_over_time(amprl_disc_reference_accuracy_ratio[10m]) > 0.99
          and min_over_time(amprl_disc_policy_accuracy_ratio[10m]) > 0.99
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "run {{ $labels.run_id }}: the discriminator separates reference and policy samples perfectly"
          description: >-
            Reference and policy accuracy have both stayed above 0.99 for 10+ minutes. A run on
            amp.optimizer=adam: use the paper's sgd (the default); else raise amp.grad_penalty
            (BENCHMARKS.md: Discriminator health).
      # D's accuracy on the batch it scores (not yet trained on) outside amp.unseen_accuracy_band's default
      # [0.3, 0.95] for 10 minutes: too strong, the style reward is near 0 on most transitions; too weak,
      # D grades an older policy (the trainer logs the same warning, StrengthMonitor).
      - alert: AmprlDiscriminatorTooStrong
        expr: amprl_unseen_policy_accuracy_ratio > 0.95
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "run {{ $labels.run_id }}: the discriminator separates the current policy on over 95% of unseen transitions"
          description: >-
            The style reward is near 0 on most of the batch and carries little gradient. Lower
            amp.learning_rate or amp.updates_per_iteration, or raise amp.grad_penalty (BENCHMARKS.md:
            Fresher discriminator negatives).
      - alert: AmprlDiscriminatorTooWeak
        expr: amprl_unseen_policy_accuracy_ratio < 0.3
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "run {{ $labels.run_id }}: the discriminator calls most of the current policy's transitions reference"
          description: >-
            D is grading an older policy, whose samples fill its replay. Set amp.current_batch_fraction=0.5,
            amp.replay_fifo=true or a smaller amp.replay_iterations (BENCHMARKS.md: A longer horizon).
      # The learner (or the embedded trainer) has done no iteration for 5 minutes while its process
      # is up: actors down, replay unreachable, or the rate limiter holding it.
      - alert: AmprlLearnerStalled
        expr: rate(amprl_iterations_total{role=~"learner|trainer"}[5m]) == 0
        for: 5m
        labels:
          severity: critical
        annotations:
          summary: "run {{ $labels.run_id }}: the {{ $labels.role }} completed no iteration in 5 minutes"
          description: >-
            Check `amprl cluster status`: live actors, the replay's queue, and its time blocked on sample.
      - alert: AmprlRoleDown
        expr: up{job=~"amprl.*"} == 0
        for: 2m
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.instance }} ({{ $labels.job }}) is not answering metrics scrapes"
