# The PPO queue and AMP table (in memory; a restart reports what it held as lost).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: replay
spec:
  replicas: 1
  strategy:
    type: Recreate
  selector:
    matchLabels:
      app.kubernetes.io/name: replay
  template:
    metadata:
      labels:
        app.kubernetes.io/name: replay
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
        - name: replay
          image: amprl:latest
          args: ["replay"]
          envFrom:
            - configMapRef:
                name: amprl-env
          env:
            - name: AMPRL_PORT
              value: "50051"
          ports:
            - name: grpc
              containerPort: 50051
            - name: metrics
              containerPort: 9100
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 50051
            initialDelaySeconds: 60
            periodSeconds: 20
            failureThreshold: 6
          resources:
            requests: {cpu: "1", memory: 2Gi}
            limits: {cpu: "2", memory: 8Gi}
          securityContext:
            allowPrivilegeEscalation: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: token
              mountPath: /var/run/secrets/amprl
              readOnly: true
      volumes:
        - name: token
          secret:
            secretName: amprl-token
---
apiVersion: v1
kind: Service
metadata:
  name: replay
spec:
  selector:
    app.kubernetes.io/name: replay
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
    - name: metrics
      port: 9100
      targetPort: metrics
