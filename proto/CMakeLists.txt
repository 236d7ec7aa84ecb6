# The wire format and services compile into one library that every other
# target links; no other target compiles generated code.
find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
set(gen ${CMAKE_CURRENT_BINARY_DIR})
set(generated)
foreach(name treeray cluster health)
  set(out ${gen}/${name}.pb.cc ${gen}/${name}.pb.h ${gen}/${name}.grpc.pb.cc ${gen}/${name}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${out}
    COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR} --cpp_out=${gen} --grpc_out=${gen}
            --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN} ${CMAKE_CURRENT_SOURCE_DIR}/${name}.proto
    DEPENDS ${name}.proto
    COMMENT "protoc ${name}.proto")
  list(APPEND generated ${gen}/${name}.pb.cc ${gen}/${name}.grpc.pb.cc)
endforeach()
add_library(treeray_proto ${generated})
# Generated code includes its imports by bare name (treeray.pb.h).
target_include_directories(treeray_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR}/.. ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(treeray_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
