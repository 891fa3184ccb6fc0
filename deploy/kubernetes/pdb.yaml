# Node drains keep at least one replica serving.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: kinserve
  labels: {app.kubernetes.io/name: kinserve}
spec:
  minAvailable: 1
  selector:
    matchLabels: {app.kubernetes.io/name: kinserve}
