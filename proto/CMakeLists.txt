# The wire format and services compile into one library that every other
# target links; no other target compiles generated code.
find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
set(gen ${CMAKE_CURRENT_BINARY_DIR})
add_custom_command(
  OUTPUT ${gen}/treeray.pb.cc ${gen}/treeray.pb.h ${gen}/treeray.grpc.pb.cc ${gen}/treeray.grpc.pb.h
  COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR} --cpp_out=${gen} --grpc_out=${gen}
          --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN} ${CMAKE_CURRENT_SOURCE_DIR}/treeray.proto
  DEPENDS treeray.proto
  COMMENT "protoc treeray.proto")
add_library(treeray_proto ${gen}/treeray.pb.cc ${gen}/treeray.grpc.pb.cc)
target_include_directories(treeray_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR}/..)
target_link_libraries(treeray_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
