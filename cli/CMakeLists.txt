# The treeray CLI: one file per subcommand over the flags they share, the
# client of a remote cluster, and what it prints.
add_library(treeray_cli cli_flags.cc embedded_scene.cc frame_report.cc model_scene.cc progress_bar.cc remote_client.cc
  tree_report.cc animate_command.cc edit_command.cc render_command.cc status_command.cc tree_command.cc)
target_include_directories(treeray_cli PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(treeray_cli PUBLIC treeray_coordinator treeray_transport_flags absl::flags
  nlohmann_json::nlohmann_json PRIVATE treeray_warnings)

add_executable(treeray treeray_main.cc)
target_link_libraries(treeray PRIVATE treeray_cli treeray_warnings absl::flags absl::flags_parse
  absl::flags_usage)
