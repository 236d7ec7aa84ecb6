# The nodes: pod treeray-node-K hosts slot K + 1 (--slot_from_ordinal) and
# is reached by its peers at treeray-node-K.treeray-node:7000 through the
# headless Service, which gives every pod a stable DNS name.
apiVersion: v1
kind: Service
metadata:
  name: treeray-node
  namespace: treeray
  labels: {app: treeray, role: node}
spec:
  clusterIP: None
  # Peers must find a node before it is ready: its slot is being filled.
  publishNotReadyAddresses: true
  selector: {app: treeray, role: node}
  ports:
    - {name: grpc, port: 7000, targetPort: 7000}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: treeray-node
  namespace: treeray
  labels: {app: treeray, role: node}
spec:
  serviceName: treeray-node
  replicas: 7
  podManagementPolicy: Parallel
  selector:
    matchLabels: {app: treeray, role: node}
  template:
    metadata:
      labels: {app: treeray, role: node}
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: node
          image: treeray:latest
          command: ["treeray-node"]
          env:
            - name: POD_NAME
              valueFrom:
                fieldRef: {fieldPath: metadata.name}
          args:
            - --listen=0.0.0.0:7000
            - --advertise=$(POD_NAME).treeray-node:7000
            - --coordinator=treeray-coordinator:7100
            - --slot_from_ordinal
          ports:
            - {name: grpc, containerPort: 7000}
          readinessProbe:
            grpc: {port: 7000}
            periodSeconds: 5
          livenessProbe:
            grpc: {port: 7000}
            initialDelaySeconds: 5
            periodSeconds: 10
          resources:
            requests: {cpu: "2", memory: 2Gi}
            limits: {memory: 16Gi}
