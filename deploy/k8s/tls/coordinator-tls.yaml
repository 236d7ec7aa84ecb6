apiVersion: apps/v1
kind: Deployment
metadata:
  name: treeray-coordinator
  namespace: treeray
spec:
  template:
    spec:
      volumes:
        - name: tls
          secret: {secretName: treeray-tls, defaultMode: 0440}
      containers:
        - name: coordinator
          args: ["--listen", "0.0.0.0:7100", "--nodes", "7", "--tls-cert", "/etc/treeray/tls/daemon.pem",
                 "--tls-key", "/etc/treeray/tls/daemon.key", "--tls-ca", "/etc/treeray/tls/ca.pem",
                 "--token-file", "/etc/treeray/tls/token"]
          volumeMounts:
            - {name: tls, mountPath: /etc/treeray/tls, readOnly: true}
          readinessProbe:
            $patch: replace
            exec:
              command: ["treeray", "health", "127.0.0.1:7100", "--tls-cert", "/etc/treeray/tls/daemon.pem",
                        "--tls-key", "/etc/treeray/tls/daemon.key", "--tls-ca", "/etc/treeray/tls/ca.pem"]
            periodSeconds: 5
          livenessProbe:
            $patch: replace
            exec:
              command: ["treeray", "health", "127.0.0.1:7100", "--tls-cert", "/etc/treeray/tls/daemon.pem",
                        "--tls-key", "/etc/treeray/tls/daemon.key", "--tls-ca", "/etc/treeray/tls/ca.pem"]
            initialDelaySeconds: 5
            periodSeconds: 10
      securityContext:
        fsGroup: 10001
