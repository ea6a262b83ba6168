# client_test's transport_test.cc and client_commands_test run the token, publish and
# subscribe commands (tools/src) in-process against a server.
facecast_add_test(client_test SOURCES client_test.cc transport_test.cc
  LIBS facecast_tools_common facecast::client facecast::server facecast::net facecast::codec)
target_include_directories(client_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../server)
facecast_add_test(client_commands_test SOURCES commands_test.cc lossy_relay_test.cc viseme_mode_test.cc
  LIBS facecast_tools_common facecast::client facecast::server facecast::net facecast::codec)
target_include_directories(client_commands_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../server)
