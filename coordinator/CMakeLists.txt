# The coordinator: membership, the held scene, the placement, frame and
# edit drivers, the gRPC service over them, the embedded cluster (every
# slot in this process) and the web view; the treeray-coordinator daemon.
add_library(treeray_coordinator activity.cc coordinator.cc coordinator_service.cc edit_driver.cc
  copies_sender.cc texture_sender.cc work_balance.cc embedded_cluster.cc frame_driver.cc held_scene.cc membership.cc node_calls.cc pass_sums.cc placement_driver.cc
  scene_document.cc scene_source.cc tree_layout.cc upload_rules.cc web_view.cc)
target_include_directories(treeray_coordinator PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(treeray_coordinator PUBLIC treeray_node treeray_common nlohmann_json::nlohmann_json PRIVATE treeray_warnings)

add_executable(treeray-coordinator treeray_coordinator_main.cc)
target_link_libraries(treeray-coordinator PRIVATE treeray_coordinator treeray_transport_flags treeray_warnings absl::flags absl::flags_parse
  absl::flags_usage)
