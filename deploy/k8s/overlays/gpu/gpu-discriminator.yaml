# the discriminator on a GPU node, with the CUDA image and --device cuda (AMPRL_DEVICE)
apiVersion: apps/v1
kind: Deployment
metadata:
  name: discriminator
spec:
  template:
    spec:
      nodeSelector:
        nvidia.com/gpu.present: "true"
      tolerations:
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
      containers:
        - name: discriminator
          image: ghcr.io/amprl/amprl:cuda
          env:
            - name: AMPRL_DEVICE
              value: cuda
          resources:
            limits:
              nvidia.com/gpu: 1
