# amprl on Kubernetes: every role of the distributed service, one image (deploy/docker/Dockerfile).
# Render with an overlay: kubectl kustomize deploy/k8s/overlays/cpu (or gpu). See the README.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
labels:
  - pairs:
      app.kubernetes.io/part-of: amprl
    includeSelectors: false
resources:
  - pvc.yaml
  - redis.yaml
  - learner.yaml
  - replay.yaml
  - discriminator.yaml
  - actor.yaml
  - networkpolicy.yaml
configMapGenerator:
  # config overrides for the run (the learner reads them; every other role gets the run's config
  # from Redis). Edit config.yaml, or patch this generator in an overlay.
  - name: amprl-config
    files:
      - config.yaml
    options:
      disableNameSuffixHash: true
  - name: amprl-env
    literals:
      - AMPRL_REDIS_URL=redis://redis:6379/0
      - AMPRL_RUN_ID=k8s
      - AMPRL_HOST=0.0.0.0
      - AMPRL_METRICS_PORT=9100
      - AMPRL_TOKEN_FILE=/var/run/secrets/amprl/token
    options:
      disableNameSuffixHash: true
