# libFuzzer targets (-DTREERAY_FUZZ=ON with clang): bin/fuzz_NAME, each with
# a seed corpus in corpus/NAME/. Run: bin/fuzz_NAME -max_total_time=60 DIR
# where DIR is a copy of its corpus (tests/fuzz/run.sh does both).
foreach(name scene_json mesh_ply mesh_obj model_gltf ray_batch scene_wire)
  add_executable(fuzz_${name} fuzz_${name}.cc)
  target_include_directories(fuzz_${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(fuzz_${name} PRIVATE treeray_node treeray_common)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
endforeach()
