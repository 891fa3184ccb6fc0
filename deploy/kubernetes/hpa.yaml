# More replicas when the pods' CPU (against their 500m request) averages over 70 %.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: kinserve
  labels: {app.kubernetes.io/name: kinserve}
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: kinserve}
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
