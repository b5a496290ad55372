# Learner and discriminator on NVIDIA GPUs (the CUDA image: deploy/docker/Dockerfile with
# --build-arg TORCH_INDEX=https://download.pytorch.org/whl/cu128), actors on CPU nodes.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: amprl
resources:
  - ../cpu
patches:
  - path: gpu-learner.yaml
  - path: gpu-discriminator.yaml
