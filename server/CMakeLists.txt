# facecast::net (server/net/) is what the server and the client share: tokens and addresses.
add_subdirectory(net)

# facecast::server — the fan-out server library (rooms, GOP cache, bounded subscriber queues,
# token checks with facecast::net, Prometheus metrics, TCP/WebSocket/TLS transports, the
# Hello/Join handshake) and the facecast-server program. The transports are split
# (transport_*.cc) so that the Beast/OpenSSL instantiations compile in parallel.
add_library(facecast_server STATIC
  src/handshake.cc
  src/options.cc
  src/log.cc
  src/metrics.cc
  src/room.cc
  src/session.cc
  src/transport_tcp.cc
  src/transport_tls.cc
  src/transport_ws_start.cc
  src/transport_ws_read.cc
  src/transport_ws_write.cc
  src/server.cc)
add_library(facecast::server ALIAS facecast_server)
target_include_directories(facecast_server PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(facecast_server
  PUBLIC facecast::model facecast::proto
  PRIVATE facecast::net facecast::codec Boost::boost OpenSSL::SSL OpenSSL::Crypto Threads::Threads)
facecast_target_defaults(facecast_server)

add_executable(facecast-server src/main.cc)
target_link_libraries(facecast-server PRIVATE facecast::server Boost::boost Threads::Threads)
facecast_target_defaults(facecast-server)
