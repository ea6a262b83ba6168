facecast_add_test(server_auth_test SOURCES auth_test.cc LIBS facecast::net)
facecast_add_test(server_options_test SOURCES options_test.cc LIBS facecast::server facecast::net)
facecast_add_test(server_test SOURCES server_test.cc LIBS facecast::server facecast::net facecast::codec)
facecast_add_test(server_cli_test SOURCES cli_test.cc LIBS facecast::server facecast::net facecast::codec)
target_compile_definitions(server_cli_test PRIVATE
  FACECAST_SERVER_EXE="$<TARGET_FILE:facecast-server>")
add_dependencies(server_cli_test facecast-server)
facecast_add_test(server_transport_test SOURCES transport_test.cc
  LIBS facecast::server facecast::net facecast::codec Boost::boost OpenSSL::SSL OpenSSL::Crypto Threads::Threads)
