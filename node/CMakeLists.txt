# The node: one tree slot's elements and tracer. The treeray-node daemon
# (gRPC) is added by the cluster issue on top of this library.
add_library(treeray_node slot_edit.cc frame_tracer.cc in_process_nodes.cc node_service.cc slot_editor.cc slot_host.cc slot_placer.cc slot_copier.cc slot_copies.cc copies_cache.cc node_metrics.cc peer_links.cc placement.cc slot_geometry.cc slot_textures.cc routing.cc ray_protocol.cc)
target_include_directories(treeray_node PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(treeray_node PUBLIC treeray_cluster treeray_common treeray_proto absl::int128 PRIVATE treeray_warnings)

add_executable(treeray-node treeray_node_main.cc)
target_link_libraries(treeray-node PRIVATE treeray_node treeray_transport_flags treeray_warnings absl::flags
  absl::flags_parse absl::flags_usage)
