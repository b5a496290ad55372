# promtool test rules tests/prometheus/amprl.rules.test.yml (run by tests/integration/test_observability.py)
rule_files:
  - ../../deploy/prometheus/rules/amprl.rules.yml
evaluation_interval: 1m
tests:
  # Unseen-batch accuracy: one run pinned at 0.99 with its style reward clipped on 80 % of the batch (too strong),
  # one at 0.99 with it clipped on 0.1 % (the defaults' D: no alert), one at 0.05 (too weak), one that dips
  # to 0.97 for 8 minutes only and is otherwise 0.8 (healthy: no alert).
  - interval: 1m
    input_series:
      - series: 'amprl_unseen_policy_accuracy_ratio{run_id="strong",role="learner",instance="s:9100",job="amprl"}'
        values: '0.99x40'
      - series: 'amprl_style_reward_zero_ratio{run_id="strong",role="learner",instance="s:9100",job="amprl"}'
        values: '0.8x40'
      - series: 'amprl_unseen_policy_accuracy_ratio{run_id="separating",role="trainer",instance="p:9100",job="amprl"}'
        values: '0.99x40'
      - series: 'amprl_style_reward_zero_ratio{run_id="separating",role="trainer",instance="p:9100",job="amprl"}'
        values: '0.001x40'
      - series: 'amprl_unseen_policy_accuracy_ratio{run_id="weak",role="trainer",instance="w:9100",job="amprl"}'
        values: '0.05x40'
      - series: 'amprl_unseen_policy_accuracy_ratio{run_id="ok",role="learner",instance="o:9100",job="amprl"}'
        values: '0.8x10 0.97x8 0.8x22'
    alert_rule_test:
      - eval_time: 9m
        alertname: AmprlDiscriminatorTooStrong
        exp_alerts: []
      - eval_time: 9m
        alertname: AmprlDiscriminatorTooWeak
        exp_alerts: []
      - eval_time: 30m
        alertname: AmprlDiscriminatorTooStrong
        exp_alerts:
          - exp_labels:
              severity: warning
              run_id: strong
              role: learner
              instance: s:9100
              job: amprl
            exp_annotations:
              summary: "run strong: the style reward is 0 on most of the batch the discriminator scores"
              description: >-
                D separates the current policy and clips its style reward to 0 on over half of the batch: those
                transitions give the policy no style gradient. A larger amp.grad_penalty or a smaller
                amp.learning_rate shrinks D's margins (docs/metrics.md).
      - eval_time: 30m
        alertname: AmprlDiscriminatorTooWeak
        exp_alerts:
          - exp_labels:
              severity: warning
              run_id: weak
              role: trainer
              instance: w:9100
              job: amprl
            exp_annotations:
              summary: "run weak: the discriminator calls most of the current policy's transitions reference"
              description: >-
                D is grading an older policy, whose samples fill its replay. Set amp.current_batch_fraction=0.5
                or a smaller amp.replay_iterations (docs/experiments/longer-horizon.md).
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
