# NOT RUN HERE (no Kubernetes cluster on these machines; checked by reading only).
# keygrasp as a fleet on one PostgreSQL: the database as a StatefulSet, a Job that seeds it,
# and the replicas as a Deployment whose run-time state (classes, exemplars, models, outcomes,
# the session registry) is in the database. Use this OR deployment.yaml (the directory store
# on a ReadWriteMany volume), not both.
#
#   kubectl create secret generic keygrasp-db --from-literal=password="$(openssl rand -hex 24)"
#   kubectl create secret generic keygrasp-admin --from-literal=token="$(openssl rand -hex 24)"
#   kubectl apply -f deploy/k8s/fleet.yaml
#
# A managed PostgreSQL (RDS, Cloud SQL, Azure) is the better choice in production: backups,
# failover and upgrades are then someone's job. This StatefulSet is one pod with one volume
# and no replication or backup; it suits a site that runs its own database and adds both.
#
# Routing. Sessions live in one pod's memory. The Service below balances connections (L4,
# kube-proxy) with ClientIP affinity: a robot's gRPC channel, and its reconnects, stay on one
# pod. It breaks when robots share a NAT address (all of them on one pod) or when an L7 proxy
# balances each RPC. Behind Envoy (or an ingress that hashes on a header), hash on the
# robot's `x-robot-id` metadata as deploy/fleet/envoy.yaml does. A call that reaches the wrong
# pod anyway gets FAILED_PRECONDITION with the owner in `x-keygrasp-session-owner` and its
# address (the pod IP below) in `x-keygrasp-session-owner-address`.
apiVersion: v1
kind: Service
metadata:
  name: keygrasp-db
  labels: { app: keygrasp-db }
spec:
  clusterIP: None
  selector: { app: keygrasp-db }
  ports:
    - { name: postgres, port: 5432, targetPort: postgres }
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: keygrasp-db
spec:
  serviceName: keygrasp-db
  replicas: 1
  selector:
    matchLabels: { app: keygrasp-db }
  template:
    metadata:
      labels: { app: keygrasp-db }
    spec:
      containers:
        - name: postgres
          image: postgres:15
          ports:
            - { name: postgres, containerPort: 5432 }
          env:
            - { name: POSTGRES_USER, value: keygrasp }
            - { name: POSTGRES_DB, value: keygrasp }
            - { name: POSTGRES_PASSWORD_FILE, value: /run/secrets/db/password }
            - { name: PGDATA, value: /var/lib/postgresql/data/pgdata }
          readinessProbe:
            exec: { command: ["pg_isready", "-U", "keygrasp", "-d", "keygrasp"] }
            periodSeconds: 5
          volumeMounts:
            - { name: data, mountPath: /var/lib/postgresql/data }
            - { name: db-password, mountPath: /run/secrets/db, readOnly: true }
      volumes:
        - name: db-password
          secret: { secretName: keygrasp-db }
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: [ReadWriteOnce]
        resources:
          requests: { storage: 10Gi }
---
# Seeds the empty database with the models shipped in the image. Idempotent: rerunning it
# (a new image with new shipped models) changes only what differs.
apiVersion: batch/v1
kind: Job
metadata:
  name: keygrasp-seed
spec:
  backoffLimit: 20
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: seed
          image: keygrasp:latest
          args: ["store", "import", "--from", "/srv/keygrasp/models",
                 "--to", "postgres://keygrasp@keygrasp-db:5432/keygrasp"]
          env:
            - { name: KEYGRASP_DB_PASSWORD_FILE, value: /run/secrets/db/password }
          volumeMounts:
            - { name: db-password, mountPath: /run/secrets/db, readOnly: true }
      volumes:
        - name: db-password
          secret: { secretName: keygrasp-db }
---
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
      terminationGracePeriodSeconds: 30
      containers:
        - name: keygrasp
          image: keygrasp:latest
          args: ["serve"]
          ports:
            - { name: grpc, containerPort: 50051 }
            - { name: http, containerPort: 8080 }
          env:
            - { name: KEYGRASP_STORE, value: "postgres://keygrasp@keygrasp-db:5432/keygrasp" }
            - { name: KEYGRASP_DB_PASSWORD_FILE, value: /run/secrets/db/password }
            - { name: KEYGRASP_LOG_FORMAT, value: json }
            # Grippers and the arm: the files shipped in the image, read only.
            - { name: KEYGRASP_MODELS_DIR, value: /srv/keygrasp/models }
            # Exemplar proposals only (outcomes are in the database): per pod, lost with it.
            - { name: KEYGRASP_OUTCOMES_DIR, value: /var/lib/keygrasp/outcomes }
            # The pod name is unique in the fleet; the pod IP is where a client reaches it.
            - name: POD_NAME
              valueFrom: { fieldRef: { fieldPath: metadata.name } }
            - name: POD_IP
              valueFrom: { fieldRef: { fieldPath: status.podIP } }
            - { name: KEYGRASP_REPLICA_ID, value: "$(POD_NAME)" }
            - { name: KEYGRASP_ADVERTISE_ADDR, value: "$(POD_IP):50051" }
            - name: KEYGRASP_ADMIN_TOKEN
              valueFrom:
                secretKeyRef: { name: keygrasp-admin, key: token, optional: true }
          # NOT_SERVING while the database is unreachable at start; SERVING once loaded.
          readinessProbe:
            grpc: { port: 50051, service: keygrasp.v1.GraspPlanner }
            periodSeconds: 5
          livenessProbe:
            grpc: { port: 50051 }
            periodSeconds: 10
            failureThreshold: 6
          volumeMounts:
            - { name: db-password, mountPath: /run/secrets/db, readOnly: true }
            - { name: proposals, mountPath: /var/lib/keygrasp/outcomes }
      volumes:
        - name: db-password
          secret: { secretName: keygrasp-db }
        - name: proposals
          emptyDir: {}
---
apiVersion: v1
kind: Service
metadata:
  name: keygrasp
spec:
  selector: { app: keygrasp }
  sessionAffinity: ClientIP
  sessionAffinityConfig:
    clientIP: { timeoutSeconds: 3600 }
  ports:
    - { name: grpc, port: 50051, targetPort: grpc, appProtocol: grpc }
    - { name: http, port: 8080, targetPort: http }
