# A sweep on Kubernetes through KubeRay (the KubeRay operator must be installed):
#   kubectl apply -k deploy/k8s/ray
# The RayJob starts a Ray cluster of amprl images, runs `amprl sweep` on it, and tears it down.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: amprl
resources:
  - rayjob.yaml
configMapGenerator:
  - name: amprl-sweep
    files:
      - sweep.yaml
    options:
      disableNameSuffixHash: true
images:
  - name: amprl
    newName: ghcr.io/amprl/amprl
    newTag: latest
