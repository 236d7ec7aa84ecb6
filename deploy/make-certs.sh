#!/usr/bin/env bash
# Makes a test certificate authority and one certificate for the cluster's
# daemons (server and client use: mTLS), with openssl, into DIR:
#   ca.pem ca.key     the authority (--tls-ca ca.pem everywhere)
#   daemon.pem daemon.key   for treeray-coordinator and every treeray-node
#   token             a random token (--token-file)
# The certificate names localhost, 127.0.0.1 and each NAME given (host
# names the daemons are reached by); by default the compose and Kubernetes
# names. For a real cluster use your own CA and a certificate per host.
# Keys and the token are mode 0600: readable by their owner alone. With
# --owner UID[:GID] (as root) they are given to the user the daemons run
# as: 10001 in deploy/Dockerfile's image, for compose's file secrets.
#   deploy/make-certs.sh DIR [--owner UID[:GID]] [NAME...]
set -euo pipefail
dir="${1:?usage: deploy/make-certs.sh DIR [--owner UID[:GID]] [NAME...]}"
shift
owner=""
if [ "${1:-}" = "--owner" ]; then
  owner="${2:?make-certs: --owner needs UID[:GID]}"
  shift 2
fi
names=("$@")
if [ ${#names[@]} -eq 0 ]; then
  names=(coordinator treeray-coordinator)
  for k in $(seq 1 15); do names+=("node$k"); done
  names+=("*.treeray-node" "*.treeray-node.default.svc.cluster.local" "treeray-coordinator.default.svc.cluster.local")
fi
command -v openssl > /dev/null || { echo "make-certs: openssl is not installed (apt-get install openssl)" >&2; exit 1; }
mkdir -p "$dir"
san="DNS:localhost,IP:127.0.0.1"
for n in "${names[@]}"; do san="$san,DNS:$n"; done
cd "$dir"
openssl req -x509 -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -days 3650 -subj "/CN=treeray test CA" \
  -keyout ca.key -out ca.pem 2> /dev/null
openssl req -newkey ec -pkeyopt ec_paramgen_curve:prime256v1 -nodes -subj "/CN=treeray daemon" \
  -keyout daemon.key -out daemon.csr 2> /dev/null
printf 'subjectAltName=%s\nextendedKeyUsage=serverAuth,clientAuth\nkeyUsage=digitalSignature,keyEncipherment\nbasicConstraints=CA:FALSE\n' \
  "$san" > daemon.ext
openssl x509 -req -in daemon.csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 825 -extfile daemon.ext \
  -out daemon.pem 2> /dev/null
rm -f daemon.csr daemon.ext ca.srl
[ -f token ] || openssl rand -hex 24 > token
chmod 600 ca.key daemon.key token
if [ -n "$owner" ]; then chown "$owner" daemon.key token; fi
echo "make-certs: $dir: ca.pem, daemon.pem/daemon.key (${#names[@]} names + localhost, 127.0.0.1), token"
