# Example: more actors while they are CPU-bound (each actor requests one core). The learner's batch
# size does not change with the actor count; more actors mean more samples per second.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: actor
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: actor
  minReplicas: 4
  maxReplicas: 32
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 80
