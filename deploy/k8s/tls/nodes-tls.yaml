apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: treeray-node
  namespace: treeray
spec:
  template:
    spec:
      volumes:
        - name: tls
          secret: {secretName: treeray-tls, defaultMode: 0440}
      containers:
        - name: node
          args:
            - --listen=0.0.0.0:7000
            - --advertise=$(POD_NAME).treeray-node:7000
            - --coordinator=treeray-coordinator:7100
            - --slot_from_ordinal
            - --tls-cert=/etc/treeray/tls/daemon.pem
            - --tls-key=/etc/treeray/tls/daemon.key
            - --tls-ca=/etc/treeray/tls/ca.pem
          volumeMounts:
            - {name: tls, mountPath: /etc/treeray/tls, readOnly: true}
          readinessProbe:
            $patch: replace
            exec:
              command: ["treeray", "health", "127.0.0.1:7000", "--tls-cert", "/etc/treeray/tls/daemon.pem",
                        "--tls-key", "/etc/treeray/tls/daemon.key", "--tls-ca", "/etc/treeray/tls/ca.pem"]
            periodSeconds: 5
          livenessProbe:
            $patch: replace
            exec:
              command: ["treeray", "health", "127.0.0.1:7000", "--tls-cert", "/etc/treeray/tls/daemon.pem",
                        "--tls-key", "/etc/treeray/tls/daemon.key", "--tls-ca", "/etc/treeray/tls/ca.pem"]
            initialDelaySeconds: 5
            periodSeconds: 10
      securityContext:
        fsGroup: 10001
