# The frame driver and the treeray CLI. The treeray-coordinator daemon
# (gRPC) is added by the cluster issue on top of this library.
add_library(treeray_coordinator coordinator.cc scene_document.cc frame_renderer.cc scene_source.cc progress_bar.cc remote_client.cc tree_report.cc web_view.cc)
target_include_directories(treeray_coordinator PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(treeray_coordinator PUBLIC treeray_node treeray_common nlohmann_json::nlohmann_json PRIVATE treeray_warnings)

add_executable(treeray treeray_main.cc)
target_link_libraries(treeray PRIVATE treeray_coordinator treeray_transport_flags treeray_warnings absl::flags absl::flags_parse
  absl::flags_usage nlohmann_json::nlohmann_json)

add_executable(treeray-coordinator treeray_coordinator_main.cc)
target_link_libraries(treeray-coordinator PRIVATE treeray_coordinator treeray_transport_flags treeray_warnings absl::flags absl::flags_parse
  absl::flags_usage)
