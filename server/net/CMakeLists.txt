# facecast::net — what the server and the client share, so that neither links the other:
# room-scoped access tokens (mint, verify; HMAC-SHA256 through OpenSSL) and the one parser of
# HOST:PORT addresses and server URLs. No Boost: the handshake fuzzer builds these sources
# too (tests/fuzz/CMakeLists.txt).
add_library(facecast_net STATIC
  src/address.cc
  src/auth.cc)
add_library(facecast::net ALIAS facecast_net)
target_include_directories(facecast_net PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(facecast_net
  PUBLIC facecast::model facecast::proto
  PRIVATE OpenSSL::Crypto)
facecast_target_defaults(facecast_net)
