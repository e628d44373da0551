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
      terminationGracePeriodSeconds: 40
      containers:
        - name: ston
          image: ston-service:latest
          ports:
            - containerPort: 8000
          env:
            - {name: STON_WORKERS, value: "2"}
            - {name: STON_MAX_IN_FLIGHT, value: "8"}
          resources:
            requests: {cpu: "1", memory: 512Mi}
            limits: {cpu: "2", memory: 1Gi}
          readinessProbe:
            httpGet: {path: /readyz, port: 8000}
            periodSeconds: 5
          livenessProbe:
            httpGet: {path: /healthz, port: 8000}
            periodSeconds: 15
            failureThreshold: 3
---
apiVersion: v1
kind: Service
metadata:
  name: ston
spec:
  selector: {app: ston}
  ports:
    - port: 80
      targetPort: 8000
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
