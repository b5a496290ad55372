# promtool test rules tests/prometheus/amprl.rules.test.yml (run by tests/integration/test_observability.py)
rule_files:
  - ../../deploy/prometheus/rules/amprl.rules.yml
evaluation_interval: 1m
tests:
  # D pinned at 1.0 / 0.995 for half an hour: overpowering fires once 10 min of history + 5 min "for" passed.
  # A second run with a healthy D (reference accuracy 0.9) must not fire.
  - interval: 1m
    input_series:
      - series: 'amprl_disc_reference_accuracy_ratio{run_id="pinned",role="discriminator",instance="d:9100",job="amprl"}'
        values: '1x40'
      - series: 'amprl_disc_policy_accuracy_ratio{run_id="pinned",role="discriminator",instance="d:9100",job="amprl"}'
        values: '0.995x40'
      - series: 'amprl_disc_reference_accuracy_ratio{run_id="healthy",role="discriminator",instance="h:9100",job="amprl"}'
        values: '0.9x40'
      - series: 'amprl_disc_policy_accuracy_ratio{run_id="healthy",role="discriminator",instance="h:9100",job="amprl"}'
        values: '1x40'
    alert_rule_test:
      - eval_time: 3m
        alertname: AmprlDiscriminatorOverpowering
        exp_alerts: []
      - eval_time: 30m
        alertname: AmprlDiscriminatorOverpowering
        exp_alerts:
          - exp_labels:
              severity: warning
              run_id: pinned
              role: discriminator
              instance: d:9100
              job: amprl
            exp_annotations:
              summary: "run pinned: the discriminator separates reference and policy samples perfectly"
              description: >-
                Reference and policy accuracy have both stayed above 0.99 for 10+ minutes. A run on
                amp.optimizer=adam: use the paper's sgd (the default); else raise amp.grad_penalty
                (BENCHMARKS.md: Discriminator health).
  # The learner iterates for 20 minutes, then stops; its process keeps being scraped.
  - interval: 1m
    input_series:
      - series: 'amprl_iterations_total{run_id="r",role="learner",instance="l:9100",job="amprl"}'
        values: '0+6x20 120x30'
      - series: 'up{instance="l:9100",job="amprl"}'
        values: '1x50'
      - series: 'up{instance="a:9100",job="amprl-actors"}'
        values: '1x10 0x40'
    alert_rule_test:
      - eval_time: 15m
        alertname: AmprlLearnerStalled
        exp_alerts: []
      - eval_time: 35m
        alertname: AmprlLearnerStalled
        exp_alerts:
          - exp_labels:
              severity: critical
              run_id: r
              role: learner
              instance: l:9100
              job: amprl
            exp_annotations:
              summary: "run r: the learner completed no iteration in 5 minutes"
              description: "Check `amprl cluster status`: live actors, the replay's queue, and its time blocked on sample."
      - eval_time: 11m
        alertname: AmprlRoleDown
        exp_alerts: []
      - eval_time: 20m
        alertname: AmprlRoleDown
        exp_alerts:
          - exp_labels:
              severity: critical
              instance: a:9100
              job: amprl-actors
            exp_annotations:
              summary: "a:9100 (amprl-actors) is not answering metrics scrapes"
