# TLS for the Kubernetes cluster: the manifests of deploy/k8s/ with every
# port TLS (mTLS between the daemons) and the coordinator's token, the
# certificates from the Secret "treeray-tls". Kubernetes' gRPC probe speaks
# plaintext only, so the probes run `treeray health` with the certificate.
#   deploy/make-certs.sh certs      # or your own CA: ca.pem, daemon.pem, daemon.key, token
#   kubectl -n treeray create secret generic treeray-tls --from-file=certs/
#   kubectl apply -k deploy/k8s/tls/
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../namespace.yaml
  - ../coordinator.yaml
  - ../nodes.yaml
patches:
  - path: coordinator-tls.yaml
  - path: nodes-tls.yaml
