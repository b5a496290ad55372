# Alerts on an amprl run (tests: tests/prometheus/amprl.rules.test.yml, `promtool test rules`).
groups:
  - name: amprl
    rules:
      # D's accuracy on the batch it scores (not yet trained on) above amp.unseen_accuracy_band's default 0.95
      # while the style reward is 0 (LSGAN's clip, D <= -1) on over half of that batch, for 10 minutes: those
      # transitions give the policy no style gradient (the trainer logs the same warning, StrengthMonitor).
      # Accuracy alone is no alert: under the defaults it is 0.91-1.00 from 1M samples in the runs that imitate
      # best, with the reward unclipped (amprl/algo/health.py). Below 0.3: D grades an older policy.
      - alert: AmprlDiscriminatorTooStrong
        expr: amprl_unseen_policy_accuracy_ratio > 0.95 and amprl_style_reward_zero_ratio > 0.5
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "run {{ $labels.run_id }}: the style reward is 0 on most of the batch the discriminator scores"
          description: >-
            D separates the current policy and clips its style reward to 0 on over half of the batch: those
            transitions give the policy no style gradient. A larger amp.grad_penalty or a smaller
            amp.learning_rate shrinks D's margins (docs/metrics.md).
      - alert: AmprlDiscriminatorTooWeak
        expr: amprl_unseen_policy_accuracy_ratio < 0.3
        for: 10m
        labels:
          severity: warning
        annotations:
          summary: "run {{ $labels.run_id }}: the discriminator calls most of the current policy's transitions reference"
          description: >-
            D is grading an older policy, whose samples fill its replay. Set amp.current_batch_fraction=0.5
            or a smaller amp.replay_iterations (docs/experiments/longer-horizon.md).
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
