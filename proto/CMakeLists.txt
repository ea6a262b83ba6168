# facecast::proto — generated protobuf classes of the stream format (facecast/proto/stream.pb.h).
add_library(facecast_proto STATIC facecast/proto/stream.proto facecast/proto/sequence.proto)
add_library(facecast::proto ALIAS facecast_proto)
protobuf_generate(TARGET facecast_proto LANGUAGE cpp
  IMPORT_DIRS ${CMAKE_CURRENT_SOURCE_DIR}
  PROTOC_OUT_DIR ${CMAKE_CURRENT_BINARY_DIR})
target_include_directories(facecast_proto PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
target_link_libraries(facecast_proto PUBLIC protobuf::libprotobuf)
set_target_properties(facecast_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
