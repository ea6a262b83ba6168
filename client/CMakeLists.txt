# facecast::client — publish to / subscribe from a facecast-server (reconnect, keyframe
# requests) over TCP, TLS, WebSocket or WebSocket over TLS; what a publisher sends (frame
# sources: live encoder, archive, viseme mode) and where a subscriber's frames go (mesh folder,
# archive). The facecast token/publish/subscribe commands (tools/) are built on it. The
# transports are split (stream_*.cc) so that the Beast/OpenSSL instantiations compile in
# parallel.
add_library(facecast_client STATIC
  src/client.cc
  src/connection.cc
  src/sinks.cc
  src/sources.cc
  src/stream_tcp.cc
  src/stream_tls.cc
  src/stream_ws_start.cc
  src/stream_ws_read.cc
  src/stream_ws_write.cc
  src/viseme_mode.cc)
add_library(facecast::client ALIAS facecast_client)
target_include_directories(facecast_client PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(facecast_client
  PUBLIC facecast::codec facecast::capture facecast::proto
  PRIVATE facecast::net Boost::boost OpenSSL::SSL OpenSSL::Crypto Threads::Threads)
facecast_target_defaults(facecast_client)
