# facecast::client — publish to / subscribe from a facecast-server (reconnect, keyframe
# requests) and the token/publish/subscribe subcommands of the facecast program.
add_library(facecast_client STATIC
  src/client.cc
  src/connection.cc
  src/commands.cc
  src/viseme_mode.cc)
add_library(facecast::client ALIAS facecast_client)
target_include_directories(facecast_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(facecast_client
  PUBLIC facecast::codec facecast::capture facecast::proto
  PRIVATE facecast::net Boost::boost OpenSSL::SSL OpenSSL::Crypto Threads::Threads)
facecast_target_defaults(facecast_client)
