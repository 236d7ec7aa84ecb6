# The coordinator: one replica; the CLI and the nodes reach it through the
# Service "treeray-coordinator" on port 7100.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: treeray-coordinator
  namespace: treeray
  labels: {app: treeray, role: coordinator}
spec:
  replicas: 1
  selector:
    matchLabels: {app: treeray, role: coordinator}
  template:
    metadata:
      labels: {app: treeray, role: coordinator}
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: coordinator
          image: treeray:latest
          command: ["treeray-coordinator"]
          # N: keep equal to the node StatefulSet's replicas (see README.md).
          args: ["--listen", "0.0.0.0:7100", "--nodes", "7"]
          ports:
            - {name: grpc, containerPort: 7100}
          readinessProbe:
            grpc: {port: 7100}
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 7100}
            initialDelaySeconds: 5
            periodSeconds: 10
          resources:
            requests: {cpu: 500m, memory: 1Gi}
            limits: {memory: 8Gi}
---
apiVersion: v1
kind: Service
metadata:
  name: treeray-coordinator
  namespace: treeray
  labels: {app: treeray, role: coordinator}
spec:
  selector: {app: treeray, role: coordinator}
  ports:
    - {name: grpc, port: 7100, targetPort: 7100}
