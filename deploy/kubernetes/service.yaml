apiVersion: v1
kind: Service
metadata:
  name: kinserve
  labels: {app.kubernetes.io/name: kinserve}
spec:
  type: ClusterIP
  selector: {app.kubernetes.io/name: kinserve}
  ports:
    - {name: http, port: 80, targetPort: http, protocol: TCP}
