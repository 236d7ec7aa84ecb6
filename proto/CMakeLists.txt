# Wire format (protobuf messages and gRPC services) arrives with the cluster
# issue; the library target treeray_proto will be defined here.
