# Stateless actors: MuJoCo rollouts streamed to the replay. `replicas` is the knob
# (kubectl scale deployment/actor --replicas=N; overlays/cpu has an HPA example).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: actor
spec:
  replicas: 4
  selector:
    matchLabels:
      app.kubernetes.io/name: actor
  template:
    metadata:
      labels:
        app.kubernetes.io/name: actor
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
        - name: actor
          image: amprl:latest
          args: ["actor"]
          envFrom:
            - configMapRef:
                name: amprl-env
          env:
            - name: AMPRL_REPLAY_ADDRESS
              value: replay:50051
          ports:
            - name: metrics
              containerPort: 9100
          livenessProbe:
            httpGet:
              path: /metrics
              port: metrics
            initialDelaySeconds: 60
            periodSeconds: 20
          resources:
            requests: {cpu: "1", memory: 1Gi}
            limits: {cpu: "1", memory: 2Gi}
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
