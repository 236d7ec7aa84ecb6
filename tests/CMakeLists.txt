include(GoogleTest)

# Shared fixtures: paths to the project's scenes, scratch files, renders.
add_library(treeray_testing testing/edit_sequences.cc testing/local_cluster.cc testing/reference_render.cc testing/test_support.cc)
target_include_directories(treeray_testing PUBLIC ${PROJECT_SOURCE_DIR})
target_compile_definitions(treeray_testing PUBLIC TREERAY_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
  TREERAY_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
target_link_libraries(treeray_testing PUBLIC treeray_cli treeray_coordinator GTest::gtest PRIVATE treeray_warnings)

# A test file does little work at run time but is most of a sanitizer
# build's compile time (gtest and gRPC templates): under ASan it is built
# at -O1, which halves that time. The code it tests, and the shared
# fixtures (the reference renderer among them), keep -O2. Not under TSan:
# there -O1 left instantiations out of line (std::string::compare) that
# the executable exports (-rdynamic), Embree's uninstrumented code then
# called the instrumented copy, and TSan reported a race inside Embree's
# device set-up that it could not see the lock of (CI of 2026-12-25).
function(treeray_test name)
  add_executable(${name} ${ARGN})
  if(TREERAY_SANITIZE AND NOT TREERAY_SANITIZE MATCHES "thread")
    target_compile_options(${name} PRIVATE -O1)
  endif()
  target_link_libraries(${name} PRIVATE treeray_testing GTest::gtest_main treeray_warnings)
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
endfunction()

treeray_test(common_test
  common/animation_test.cc
  common/camera_test.cc
  common/geometry_test.cc
  common/image_test.cc
  common/intersector_test.cc
  common/slot_intersector_test.cc
  common/interval_rules_test.cc
  common/element_store_test.cc
  common/image_rows_test.cc
  common/interval_tree_test.cc
  common/placement_plan_test.cc
  common/mesh_loader_test.cc
  common/model_loader_test.cc
  common/optics_test.cc
  common/primitives_test.cc
  common/sampling_test.cc
  common/scene_edits_test.cc
  common/scene_loader_test.cc
  common/shading_test.cc
  common/surface_hit_test.cc
  common/texture_test.cc
  common/tree_slots_test.cc
)
treeray_test(node_test node/copies_cache_test.cc node/frame_tracer_test.cc node/node_service_test.cc node/peer_links_test.cc node/placement_test.cc node/routing_test.cc node/ray_protocol_test.cc node/slot_textures_test.cc node/film_test.cc
             node/wire_test.cc)
treeray_test(render_test coordinator/cli_test.cc coordinator/coordinator_test.cc coordinator/copies_test.cc coordinator/edit_test.cc coordinator/golden_test.cc coordinator/scene_document_test.cc
  coordinator/memory_test.cc coordinator/model_scene_test.cc coordinator/progressive_test.cc coordinator/stiff_scene_test.cc
  coordinator/work_balance_test.cc)
add_dependencies(render_test treeray)
# Real daemons on 127.0.0.1 ephemeral ports.
treeray_test(cluster_test cluster/cluster_test.cc cluster/edit_cluster_test.cc cluster/security_test.cc cluster/garbage_test.cc
             cluster/web_view_test.cc cluster/placement_caps_test.cc cluster/film_bounds_test.cc)
add_dependencies(cluster_test treeray treeray-node treeray-coordinator)
add_subdirectory(bench)

# Deployment files, checked without a container engine; the multi-host
# test runs where network namespaces can be made (exit 77 = skipped).
find_package(Python3 COMPONENTS Interpreter REQUIRED)
add_test(NAME deploy_manifests COMMAND Python3::Interpreter ${PROJECT_SOURCE_DIR}/deploy/check_deploy.py)
add_test(NAME deploy_compose_config
  COMMAND sh -c "command -v docker-compose >/dev/null || { echo 'skipped: no docker-compose'; exit 77; }; docker-compose -f '${PROJECT_SOURCE_DIR}/deploy/docker-compose.yml' config -q && echo 'compose file valid'")
set_tests_properties(deploy_compose_config PROPERTIES SKIP_RETURN_CODE 77)
add_test(NAME deploy_multi_host_netns
  COMMAND bash ${PROJECT_SOURCE_DIR}/deploy/netns/multi_host_test.sh ${CMAKE_RUNTIME_OUTPUT_DIRECTORY} ${PROJECT_SOURCE_DIR})
set_tests_properties(deploy_multi_host_netns PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120)
# The compose cluster run for real: builds the daemon image (about 10 min on
# 2 cores), so it runs alone; skipped (77) where dockerd cannot run.
add_test(NAME docker_compose_cluster
  COMMAND bash ${PROJECT_SOURCE_DIR}/tests/docker/compose_test.sh ${CMAKE_RUNTIME_OUTPUT_DIRECTORY} ${PROJECT_SOURCE_DIR})
set_tests_properties(docker_compose_cluster PROPERTIES LABELS docker SKIP_RETURN_CODE 77 TIMEOUT 3000 RUN_SERIAL TRUE)
