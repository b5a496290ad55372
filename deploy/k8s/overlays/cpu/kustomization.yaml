# CPU everywhere: kubectl apply -k deploy/k8s/overlays/cpu
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: amprl
resources:
  - namespace.yaml
  - ../../base
  - actor-hpa.yaml
images:
  - name: amprl
    newName: ghcr.io/amprl/amprl  # where you pushed deploy/docker/Dockerfile's image
    newTag: latest
