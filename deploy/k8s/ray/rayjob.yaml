apiVersion: ray.io/v1
kind: RayJob
metadata:
  name: amprl-sweep
  labels:
    app.kubernetes.io/part-of: amprl
    app.kubernetes.io/name: amprl-sweep
spec:
  entrypoint: amprl sweep /etc/amprl/sweep.yaml --out /runs/sweeps
  shutdownAfterJobFinishes: true
  ttlSecondsAfterFinished: 3600
  submissionMode: K8sJobMode
  rayClusterSpec:
    rayVersion: "2.61.0"
    headGroupSpec:
      rayStartParams:
        num-cpus: "0"   # the head schedules; trials run on the workers
      template:
        metadata:
          labels:
            app.kubernetes.io/part-of: amprl
            app.kubernetes.io/name: amprl-sweep
        spec:
          containers:
            - name: ray-head
              image: amprl:latest
              resources:
                requests: {cpu: "1", memory: 2Gi}
                limits: {cpu: "2", memory: 4Gi}
              volumeMounts:
                - {name: runs, mountPath: /runs}
                - {name: sweep, mountPath: /etc/amprl, readOnly: true}
          volumes:
            - name: runs
              persistentVolumeClaim:
                claimName: amprl-runs
            - name: sweep
              configMap:
                name: amprl-sweep
    workerGroupSpecs:
      - groupName: trials
        replicas: 4
        minReplicas: 1
        maxReplicas: 16
        rayStartParams: {}
        template:
          metadata:
            labels:
              app.kubernetes.io/part-of: amprl
              app.kubernetes.io/name: amprl-sweep
          spec:
            containers:
              - name: ray-worker
                image: amprl:latest
                resources:
                  requests: {cpu: "4", memory: 8Gi}
                  limits: {cpu: "4", memory: 8Gi}
                volumeMounts:
                  - {name: runs, mountPath: /runs}
                  - {name: sweep, mountPath: /etc/amprl, readOnly: true}
            volumes:
              - name: runs
                persistentVolumeClaim:
                  claimName: amprl-runs
              - name: sweep
                configMap:
                  name: amprl-sweep
