add_library(treeray_common
  animation.cc
  camera.cc
  cpu_time.cc
  element_store.cc huge_pages.cc
  embree_device.cc
  geometry.cc
  http_server.cc
  image.cc
  image_rows.cc
  interval_rules.cc
  interval_tree.cc
  placement_plan.cc
  log_line.cc
  intersector.cc
  slot_intersector.cc
  mesh_loader.cc
  model_loader.cc tiny_gltf_impl.cc
  optics.cc
  primitives.cc
  process_memory.cc
  surface_hit.cc
  token.cc
  ray.cc
  sampling.cc
  scene.cc
  scene_edits.cc
  scene_loader.cc
  scene_tree.cc
  shading.cc
  thread_pool.cc
  texture.cc
  tree_slots.cc
)
target_include_directories(treeray_common PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(treeray_common
  PUBLIC absl::status absl::statusor absl::strings absl::str_format absl::synchronization
         absl::flat_hash_map absl::flat_hash_set absl::btree glm::glm embree Threads::Threads
  PRIVATE treeray_warnings nlohmann_json::nlohmann_json assimp::assimp tinyobjloader::tinyobjloader
          ${CMAKE_DL_LIBS} PNG::PNG civetweb::civetweb)

# Third-party code compiled in, with its own warnings left to its authors.
set_source_files_properties(tiny_gltf_impl.cc PROPERTIES COMPILE_OPTIONS "-w")
target_compile_definitions(treeray_common PRIVATE TINYGLTF_NO_STB_IMAGE TINYGLTF_NO_STB_IMAGE_WRITE
                                                  TINYGLTF_NO_EXTERNAL_IMAGE)

# OpenImageIO and the 300-odd libraries it pulls in live in a module that
# common/image.cc loads on first use, beside the executables.
if(TREERAY_IMAGE_IO)
  add_library(treeray_image_io MODULE image_io_module.cc)
  set_target_properties(treeray_image_io PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${CMAKE_RUNTIME_OUTPUT_DIRECTORY}
                                                    CXX_VISIBILITY_PRESET hidden)
  target_include_directories(treeray_image_io PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(treeray_image_io PRIVATE treeray_warnings PkgConfig::OIIO)
  # Whatever links the common library may write images: the module is built with it.
  add_dependencies(treeray_common treeray_image_io)
endif()
