# The node: one tree slot's elements and tracer. The treeray-node daemon
# (gRPC) is added by the cluster issue on top of this library.
add_library(treeray_node daemon.cc tree_edit.cc frame_tracer.cc grpc_status.cc in_process_nodes.cc node_host.cc node_metrics.cc peer_links.cc placement.cc processor.cc routing.cc scene_wire.cc slot_node.cc transport.cc wire.cc)
target_include_directories(treeray_node PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(treeray_node PUBLIC treeray_common treeray_proto absl::int128 PRIVATE treeray_warnings)

# The TLS and token flags all three binaries take.
add_library(treeray_transport_flags transport_flags.cc)
target_link_libraries(treeray_transport_flags PUBLIC treeray_node PRIVATE treeray_warnings absl::flags)

add_executable(treeray-node treeray_node_main.cc)
target_link_libraries(treeray-node PRIVATE treeray_node treeray_transport_flags treeray_warnings absl::flags
  absl::flags_parse absl::flags_usage)
