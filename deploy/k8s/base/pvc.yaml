# Run folders (config.yaml, checkpoint.pt, discriminator.pt, metrics.jsonl, tb/). The learner and the
# discriminator both write into the run folder, so the claim is ReadWriteMany (e.g. NFS, CephFS,
# EFS, Filestore); collect runs with `kubectl cp` from the learner pod (README).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: amprl-runs
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 20Gi
