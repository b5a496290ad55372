# PPO on replayed batches; owns the run folder (resumes it after a restart: --resume-existing).
# One learner per run: Recreate, never two at once.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: learner
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: learner
  template:
    metadata:
      labels:
        app.kubernetes.io/name: learner
        app.kubernetes.io/part-of: amprl
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9100"
        prometheus.io/path: /metrics
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      terminationGracePeriodSeconds: 60
      containers:
        - name: learner
          image: amprl:latest
          args: ["learner", "--out", "/runs/k8s", "--resume-existing"]
          envFrom:
            - configMapRef:
                name: amprl-env
          env:
            - name: AMPRL_REPLAY_ADDRESS
              value: replay:50051
            - name: AMPRL_PORT
              value: "50052"
            - name: AMPRL_CONFIG
              value: /etc/amprl/config.yaml
          ports:
            - name: grpc
              containerPort: 50052
            - name: metrics
              containerPort: 9100
          readinessProbe:
            grpc:
              port: 50052
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 50052
            initialDelaySeconds: 60
            periodSeconds: 20
            failureThreshold: 6
          resources:
            requests: {cpu: "2", memory: 4Gi}
            limits: {cpu: "4", memory: 8Gi}
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: token
              mountPath: /var/run/secrets/amprl
              readOnly: true
            - name: runs
              mountPath: /runs
            - name: config
              mountPath: /etc/amprl
              readOnly: true
      volumes:
        - name: token
          secret:
            secretName: amprl-token
        - name: runs
          persistentVolumeClaim:
            claimName: amprl-runs
        - name: config
          configMap:
            name: amprl-config
---
apiVersion: v1
kind: Service
metadata:
  name: learner
spec:
  selector:
    app.kubernetes.io/name: learner
  ports:
    - name: grpc
      port: 50052
      targetPort: grpc
    - name: metrics
      port: 9100
      targetPort: metrics
