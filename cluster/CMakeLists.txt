# The protocol layer between common/ and node/: the wire codecs of rays,
# scenes, films and statistics, the packet and counter types, gRPC status
# mapping, the transport (TLS, tokens, channels) and the daemons' server
# scaffolding. It knows no node and no coordinator.
add_library(treeray_cluster channels.cc daemon.cc film_tile_pool.cc film_wire.cc frame_counters.cc frame_stats.cc grpc_status.cc packets.cc
  ray_wire.cc scene_wire.cc transport.cc)
target_include_directories(treeray_cluster PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(treeray_cluster PUBLIC treeray_common treeray_proto PRIVATE treeray_warnings)

# The TLS and token flags all three binaries take.
add_library(treeray_transport_flags transport_flags.cc)
target_link_libraries(treeray_transport_flags PUBLIC treeray_cluster PRIVATE treeray_warnings absl::flags)
