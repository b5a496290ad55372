# AMP discriminator rounds; checkpoints discriminator.pt into the run folder.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: discriminator
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: discriminator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: discriminator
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
        - name: discriminator
          image: amprl:latest
          args: ["discriminator"]
          envFrom:
            - configMapRef:
                name: amprl-env
          env:
            - name: AMPRL_REPLAY_ADDRESS
              value: replay:50051
            - name: AMPRL_PORT
              value: "50053"
          ports:
            - name: grpc
              containerPort: 50053
            - name: metrics
              containerPort: 9100
          readinessProbe:
            grpc:
              port: 50053
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 50053
            initialDelaySeconds: 60
            periodSeconds: 20
            failureThreshold: 6
          resources:
            requests: {cpu: "1", memory: 2Gi}
            limits: {cpu: "2", memory: 4Gi}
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
      volumes:
        - name: token
          secret:
            secretName: amprl-token
        - name: runs
          persistentVolumeClaim:
            claimName: amprl-runs
---
apiVersion: v1
kind: Service
metadata:
  name: discriminator
spec:
  selector:
    app.kubernetes.io/name: discriminator
  ports:
    - name: grpc
      port: 50053
      targetPort: grpc
    - name: metrics
      port: 9100
      targetPort: metrics
