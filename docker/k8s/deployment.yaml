# The STON route service on Kubernetes.  The image name is a placeholder:
# push the image you built (docker/build.sh or docker build) to your
# registry and put its name here, e.g. registry.example.com/ston-service:0.1.0.
# Layers are kept in PostGIS, shared by every replica: create the Secret
#   kubectl create secret generic ston \
#     --from-literal=database-url='postgresql://ston:PASSWORD@postgis.db:5432/ston' \
#     --from-literal=admin-token="$(openssl rand -hex 32)"
# Without it, each replica keeps layers in its own emptyDir, which replicas
# do not share: run one replica then, or set the Secret.  Apart from the
# layers, the service keeps no state and scales as replicas behind the Service.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: ston
  labels: {app: ston}
spec:
  replicas: 2
  selector:
    matchLabels: {app: ston}
  template:
    metadata:
      labels: {app: ston}
    spec:
      # Longer than the longest deadline (STON_MAX_DEADLINE_MS, 30 s) plus
      # uvicorn's graceful shutdown, so a solve in flight finishes.
      terminationGracePeriodSeconds: 45
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile: {type: RuntimeDefault}
      containers:
        - name: ston
          image: REGISTRY/ston-service:0.1.0
          imagePullPolicy: IfNotPresent
          ports:
            - {name: http, containerPort: 8000}
          env:
            - {name: STON_CORS_ORIGINS, value: "[]"}
            - name: STON_DATABASE_URL
              valueFrom: {secretKeyRef: {name: ston, key: database-url, optional: true}}
            - name: STON_ADMIN_TOKEN
              valueFrom: {secretKeyRef: {name: ston, key: admin-token, optional: true}}
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities: {drop: ["ALL"]}
          # The service runs one worker per core of limits.cpu (STON_WORKERS
          # unset).  Measured: about 160 MB per idle worker and a peak near
          # 300 MB for a request at the body limit (bench/load_test.py
          # --memory-only), so two workers and the supervisor fit in 1 GiB.
          resources:
            requests: {cpu: "1", memory: 512Mi}
            limits: {cpu: "2", memory: 1Gi}
          readinessProbe:
            httpGet: {path: /readyz, port: http}
            periodSeconds: 5
          livenessProbe:
            httpGet: {path: /healthz, port: http}
            periodSeconds: 15
            failureThreshold: 3
          volumeMounts:
            - {name: tmp, mountPath: /tmp}
            - {name: layers, mountPath: /var/lib/ston}
      volumes:
        - name: tmp
          emptyDir: {medium: Memory, sizeLimit: 64Mi}
        - name: layers
          emptyDir: {sizeLimit: 2Gi}
---
apiVersion: v1
kind: Service
metadata:
  name: ston
spec:
  selector: {app: ston}
  ports:
    - {port: 80, targetPort: http}
---
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: ston
spec:
  minAvailable: 1
  selector:
    matchLabels: {app: ston}
---
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: ston
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: ston
  minReplicas: 2
  maxReplicas: 20
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
