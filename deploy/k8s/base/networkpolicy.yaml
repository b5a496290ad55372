# Who may reach whom. Everything not allowed here is denied for amprl's pods:
#   replay  :50051  ← actors, learner, discriminator
#   learner :50052, discriminator :50053 (health + status) ← amprl pods (e.g. `amprl cluster status`)
#   redis   :6379   ← amprl's roles only
#   :9100 metrics   ← Prometheus (pods labelled app.kubernetes.io/name=prometheus, any namespace)
# Kubelet probes come from the node and are not subject to these policies on common CNIs.
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: amprl-default-deny-ingress
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/part-of: amprl
  policyTypes: ["Ingress"]
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: replay-from-roles
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: replay
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - podSelector:
            matchExpressions:
              - {key: app.kubernetes.io/name, operator: In, values: [actor, learner, discriminator]}
      ports:
        - {protocol: TCP, port: 50051}
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: status-from-amprl
spec:
  podSelector:
    matchExpressions:
      - {key: app.kubernetes.io/name, operator: In, values: [learner, discriminator]}
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - podSelector:
            matchLabels:
              app.kubernetes.io/part-of: amprl
      ports:
        - {protocol: TCP, port: 50052}
        - {protocol: TCP, port: 50053}
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: redis-from-roles
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/name: redis
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - podSelector:
            matchExpressions:
              - {key: app.kubernetes.io/name, operator: In, values: [actor, learner, discriminator, replay, amprl-sweep]}
      ports:
        - {protocol: TCP, port: 6379}
---
apiVersion: networking.k8s.io/v1
kind: NetworkPolicy
metadata:
  name: metrics-from-prometheus
spec:
  podSelector:
    matchLabels:
      app.kubernetes.io/part-of: amprl
  policyTypes: ["Ingress"]
  ingress:
    - from:
        - namespaceSelector: {}
          podSelector:
            matchLabels:
              app.kubernetes.io/name: prometheus
      ports:
        - {protocol: TCP, port: 9100}
