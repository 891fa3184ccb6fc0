# kinserve replicas: stateless (robots live in the object store of KINSERVE_STORE), so any number can run.
#
# Memory model per pod (one worker): ~200 MiB for the interpreter, Pinocchio and FastAPI, plus the model
# cache (KINSERVE_MODEL_CACHE_BYTES, 256 MiB), plus up to KINSERVE_COMPUTE_THREADS requests of at most
# KINSERVE_MAX_WORK_BYTES working memory each (2 × 128 MiB), plus the answers admitted and not yet sent
# (KINSERVE_MAX_PENDING_ANSWER_BYTES, 128 MiB): 840 MiB at worst, under the 1 GiB limit with room to spare.
# The request (512 MiB) is the usual working set: baseline and a warm cache.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: kinserve
  labels: {app.kubernetes.io/name: kinserve}
spec:
  replicas: 2
  revisionHistoryLimit: 3
  selector:
    matchLabels: {app.kubernetes.io/name: kinserve}
  strategy:
    type: RollingUpdate
    rollingUpdate: {maxUnavailable: 0, maxSurge: 1}
  template:
    metadata:
      labels: {app.kubernetes.io/name: kinserve}
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8000"
        prometheus.io/path: "/metrics"
    spec:
      automountServiceAccountToken: false
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001      # the image's user
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels: {app.kubernetes.io/name: kinserve}
      containers:
        - name: kinserve
          image: kinserve:latest   # docker build -t <registry>/kinserve:<version> . and push; set it here
          imagePullPolicy: IfNotPresent
          ports:
            - {name: http, containerPort: 8000, protocol: TCP}
          envFrom:
            - configMapRef: {name: kinserve}
            - secretRef: {name: kinserve}
          resources:
            requests: {cpu: "500m", memory: "512Mi"}
            limits: {cpu: "2", memory: "1Gi"}
          securityContext:
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
            capabilities: {drop: ["ALL"]}
          volumeMounts:
            - {name: tmp, mountPath: /tmp}     # uploads spool here (multipart), and the mesh cache (configmap)
          startupProbe:
            httpGet: {path: /health, port: http}
            periodSeconds: 2
            failureThreshold: 30
          readinessProbe:
            httpGet: {path: /health, port: http}
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          livenessProbe:          # /health answers 200 while the process serves, even if the store is down
            httpGet: {path: /health, port: http}
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          lifecycle:
            preStop:              # let the Service drop this pod before it stops taking connections
              exec: {command: ["sleep", "5"]}
      volumes:
        - name: tmp
          emptyDir: {sizeLimit: 256Mi}
