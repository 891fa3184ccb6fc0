# The API token and the object store's credentials. Replace the values before applying, or create it with
#   kubectl create secret generic kinserve --from-literal=KINSERVE_API_TOKEN=… \
#     --from-literal=AWS_ACCESS_KEY_ID=… --from-literal=AWS_SECRET_ACCESS_KEY=…
# (on EKS an IAM role for the service account replaces the two AWS keys).
apiVersion: v1
kind: Secret
metadata:
  name: kinserve
  labels: {app.kubernetes.io/name: kinserve}
type: Opaque
stringData:
  KINSERVE_API_TOKEN: "change-me"
  AWS_ACCESS_KEY_ID: "change-me"
  AWS_SECRET_ACCESS_KEY: "change-me"
