# keygrasp on Kubernetes: Deployment + Service + the models volume.
#
# Session affinity. A session (its pSDF grid and keypoint observations) lives in the memory
# of the pod that opened it. A gRPC channel is one long-lived HTTP/2 connection, and
# kube-proxy balances connections, not requests (L4), so every RPC a robot sends on its
# channel reaches the same pod. `sessionAffinity: ClientIP` below keeps a robot that
# reconnects (network blip) on that pod too. Do NOT put a per-request (L7) gRPC balancer in
# front (an Envoy/Istio/Linkerd route balancing each RPC) unless it hashes on the client
# address: it would scatter one session's RPCs over pods, which answer NOT_FOUND. A session
# whose pod went away also answers NOT_FOUND; clients then open a new session and re-send
# their frames (a session is a few seconds of frames, not durable state).
#
# Models. The store is a PersistentVolumeClaim mounted at /srv/keygrasp/models. Exemplar
# uploads write to it atomically and retrain in the pod that received the upload; other
# replicas load the store at start, so after uploads run
# `kubectl rollout restart deployment/keygrasp` (pods drain their sessions on SIGTERM).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: keygrasp
  labels: { app: keygrasp }
spec:
  replicas: 2
  selector:
    matchLabels: { app: keygrasp }
  template:
    metadata:
      labels: { app: keygrasp }
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      # Long enough for a plan in flight to finish after SIGTERM.
      terminationGracePeriodSeconds: 30
      initContainers:
        # First start on an empty volume: seed it with the models shipped in the image.
        - name: seed-models
          image: keygrasp:latest
          command: ["sh", "-c", "[ -d /models/classes ] || cp -r /srv/keygrasp/models/. /models/"]
          volumeMounts:
            - { name: models, mountPath: /models }
      containers:
        - name: keygrasp
          image: keygrasp:latest
          args: ["serve"]
          ports:
            - { name: grpc, containerPort: 50051 }
            - { name: http, containerPort: 8080 }
          env:
            - { name: KEYGRASP_MODELS_DIR, value: /srv/keygrasp/models-store }
            # Reported outcomes and exemplar proposals, on the same persistent volume.
            - { name: KEYGRASP_OUTCOMES_DIR, value: /srv/keygrasp/models-store/outcomes }
            - { name: KEYGRASP_LOG_FORMAT, value: json }
            - name: KEYGRASP_ADMIN_TOKEN
              valueFrom:
                secretKeyRef: { name: keygrasp-admin, key: token, optional: true }
          volumeMounts:
            - { name: models, mountPath: /srv/keygrasp/models-store }
          # gRPC health (grpc.health.v1): alive = the process answers; ready = the
          # planner service reports SERVING (models loaded).
          livenessProbe:
            grpc: { port: 50051, service: "" }
            initialDelaySeconds: 5
            periodSeconds: 10
          readinessProbe:
            grpc: { port: 50051, service: keygrasp.v1.GraspPlanner }
            periodSeconds: 5
          startupProbe:
            grpc: { port: 50051, service: "" }
            failureThreshold: 30
            periodSeconds: 2
          resources:
            # Memory is bounded by sessions.max_total_memory_bytes (2 GiB by default) plus
            # the models; CPU: fusion and planning use blocking threads.
            requests: { cpu: "1", memory: 512Mi }
            limits: { cpu: "2", memory: 3Gi }
      volumes:
        - name: models
          persistentVolumeClaim: { claimName: keygrasp-models }
---
apiVersion: v1
kind: Service
metadata:
  name: keygrasp
  labels: { app: keygrasp }
spec:
  selector: { app: keygrasp }
  sessionAffinity: ClientIP
  sessionAffinityConfig:
    clientIP: { timeoutSeconds: 3600 }
  ports:
    - { name: grpc, port: 50051, targetPort: grpc, appProtocol: grpc }
    - { name: http, port: 8080, targetPort: http }
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: keygrasp-models
spec:
  # Several replicas mount it: needs a ReadWriteMany class (NFS, CephFS, EFS...).
  accessModes: [ReadWriteMany]
  resources:
    requests: { storage: 1Gi }
