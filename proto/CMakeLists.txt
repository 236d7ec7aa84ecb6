# The wire format compiles into one library that every other target links;
# no other target compiles generated code.
protobuf_generate_cpp(TREERAY_PROTO_SRCS TREERAY_PROTO_HDRS treeray.proto)
add_library(treeray_proto ${TREERAY_PROTO_SRCS})
target_include_directories(treeray_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR}/..)
target_link_libraries(treeray_proto PUBLIC protobuf::libprotobuf)
