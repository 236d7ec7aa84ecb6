# TLS for the compose cluster: every port (the coordinator's, the nodes',
# the streams between nodes, the health checks) is TLS with client
# certificates between the daemons (mTLS), and the coordinator asks clients
# for the token. The certificates come from compose secrets (files mounted
# at /run/secrets/); make a test CA with deploy/make-certs.sh:
#   deploy/make-certs.sh deploy/certs --owner 10001   # the image runs as uid 10001
#   docker-compose -f deploy/docker-compose.yml -f deploy/docker-compose.tls.yml up -d
#   build/bin/treeray render scenes/bunny.json -o bunny.png --coordinator 127.0.0.1:7100 \
#     --tls-ca deploy/certs/ca.pem --token-file deploy/certs/token
# TREERAY_CERTS (default ./certs, beside this file) names another folder.
version: "3.8"

secrets:
  treeray_ca: {file: "${TREERAY_CERTS:-./certs}/ca.pem"}
  treeray_cert: {file: "${TREERAY_CERTS:-./certs}/daemon.pem"}
  treeray_key: {file: "${TREERAY_CERTS:-./certs}/daemon.key"}
  treeray_token: {file: "${TREERAY_CERTS:-./certs}/token"}

services:
  coordinator:
    secrets: [treeray_ca, treeray_cert, treeray_key, treeray_token]
    command: ["--listen", "0.0.0.0:7100", "--nodes", "7", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca", "--token-file", "/run/secrets/treeray_token"]
    healthcheck:
      test: ["CMD", "treeray", "health", "127.0.0.1:7100", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
  node1:
    secrets: [treeray_ca, treeray_cert, treeray_key]
    command: ["--listen", "0.0.0.0:7000", "--advertise", "node1:7000", "--coordinator", "coordinator:7100", "--slot", "1", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
    healthcheck:
      test: ["CMD", "treeray", "health", "127.0.0.1:7000", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
  node2:
    secrets: [treeray_ca, treeray_cert, treeray_key]
    command: ["--listen", "0.0.0.0:7000", "--advertise", "node2:7000", "--coordinator", "coordinator:7100", "--slot", "2", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
    healthcheck:
      test: ["CMD", "treeray", "health", "127.0.0.1:7000", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
  node3:
    secrets: [treeray_ca, treeray_cert, treeray_key]
    command: ["--listen", "0.0.0.0:7000", "--advertise", "node3:7000", "--coordinator", "coordinator:7100", "--slot", "3", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
    healthcheck:
      test: ["CMD", "treeray", "health", "127.0.0.1:7000", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
  node4:
    secrets: [treeray_ca, treeray_cert, treeray_key]
    command: ["--listen", "0.0.0.0:7000", "--advertise", "node4:7000", "--coordinator", "coordinator:7100", "--slot", "4", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
    healthcheck:
      test: ["CMD", "treeray", "health", "127.0.0.1:7000", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
  node5:
    secrets: [treeray_ca, treeray_cert, treeray_key]
    command: ["--listen", "0.0.0.0:7000", "--advertise", "node5:7000", "--coordinator", "coordinator:7100", "--slot", "5", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
    healthcheck:
      test: ["CMD", "treeray", "health", "127.0.0.1:7000", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
  node6:
    secrets: [treeray_ca, treeray_cert, treeray_key]
    command: ["--listen", "0.0.0.0:7000", "--advertise", "node6:7000", "--coordinator", "coordinator:7100", "--slot", "6", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
    healthcheck:
      test: ["CMD", "treeray", "health", "127.0.0.1:7000", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
  node7:
    secrets: [treeray_ca, treeray_cert, treeray_key]
    command: ["--listen", "0.0.0.0:7000", "--advertise", "node7:7000", "--coordinator", "coordinator:7100", "--slot", "7", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
    healthcheck:
      test: ["CMD", "treeray", "health", "127.0.0.1:7000", "--tls-cert", "/run/secrets/treeray_cert", "--tls-key", "/run/secrets/treeray_key", "--tls-ca", "/run/secrets/treeray_ca"]
