# Fuzz targets for the archive/packet decoder, the live-stream framing, the viseme library,
# the WAV reader and the server's handshake reader.
#
# Always: a replay executable per target (the target's .cc + replay_main.cc) that runs
# every file of its seed corpus, registered as the test <target>_replay; works with gcc.
# With -DFACECAST_FUZZ=ON (clang only): also the libFuzzer binaries fuzz_archive and
# fuzz_framing, and the facecast libraries are instrumented for coverage and ASan/UBSan:
#   ./fuzz_archive -max_total_time=60 CORPUS_COPY/
# facecast_make_corpus regenerates the seed corpus (not run by the tests):
#   facecast_make_corpus tests/fuzz/corpus
if(FACECAST_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "FACECAST_FUZZ needs clang (CC=clang CXX=clang++)")
  endif()
  # Coverage instrumentation and sanitizers for every facecast target (libraries included),
  # applied through the shared flags target; real fuzzer binaries add -fsanitize=fuzzer.
  target_compile_options(facecast_build_flags INTERFACE
    -fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer
    -fno-sanitize-recover=undefined)
  target_link_options(facecast_build_flags INTERFACE -fsanitize=address,undefined)
endif()

foreach(target fuzz_archive fuzz_framing fuzz_viseme_library)
  string(REPLACE "fuzz_" "" corpus ${target})
  add_executable(${target}_replay ${target}.cc replay_main.cc)
  target_link_libraries(${target}_replay PRIVATE facecast::codec facecast::capture)
  facecast_target_defaults(${target}_replay)
  add_test(NAME ${target}_replay
           COMMAND ${target}_replay ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${corpus})
  set_tests_properties(${target}_replay PROPERTIES TIMEOUT 120)
  if(FACECAST_FUZZ)
    add_executable(${target} ${target}.cc)
    target_link_libraries(${target} PRIVATE facecast::codec facecast::capture)
    facecast_target_defaults(${target})
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  endif()
endforeach()

# The bi-level mask decoder, private to the codec library (codec/src/bilevel_mask.h).
add_executable(fuzz_mask_replay fuzz_mask.cc replay_main.cc)
target_link_libraries(fuzz_mask_replay PRIVATE facecast::codec)
target_include_directories(fuzz_mask_replay PRIVATE ${PROJECT_SOURCE_DIR}/codec/src)
facecast_target_defaults(fuzz_mask_replay)
add_test(NAME fuzz_mask_replay COMMAND fuzz_mask_replay ${CMAKE_CURRENT_SOURCE_DIR}/corpus/mask)
set_tests_properties(fuzz_mask_replay PROPERTIES TIMEOUT 120)
if(FACECAST_FUZZ)
  add_executable(fuzz_mask fuzz_mask.cc)
  target_link_libraries(fuzz_mask PRIVATE facecast::codec)
  target_include_directories(fuzz_mask PRIVATE ${PROJECT_SOURCE_DIR}/codec/src)
  facecast_target_defaults(fuzz_mask)
  target_compile_options(fuzz_mask PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_mask PRIVATE -fsanitize=fuzzer)
endif()

# The audio reader of the speech front-end (capture library, libavformat + libswresample).
add_executable(fuzz_wav_replay fuzz_wav.cc replay_main.cc)
target_link_libraries(fuzz_wav_replay PRIVATE facecast::capture)
facecast_target_defaults(fuzz_wav_replay)
add_test(NAME fuzz_wav_replay COMMAND fuzz_wav_replay ${CMAKE_CURRENT_SOURCE_DIR}/corpus/wav)
set_tests_properties(fuzz_wav_replay PROPERTIES TIMEOUT 120)
if(FACECAST_FUZZ)
  add_executable(fuzz_wav fuzz_wav.cc)
  target_link_libraries(fuzz_wav PRIVATE facecast::capture)
  facecast_target_defaults(fuzz_wav)
  target_compile_options(fuzz_wav PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_wav PRIVATE -fsanitize=fuzzer)
endif()

# The server's handshake reader (length prefix, Envelope, Hello/Join, token HMAC), built from
# server/src/handshake.cc, server/net/src/auth.cc and the codec's framing.cc (which needs only protobuf),
# so that it needs neither Boost nor FACECAST_NETWORK nor the media libraries. The fixed
# secret and time are shared with make_corpus.cc's seed tokens.
set(FACECAST_FUZZ_SECRET "fuzz-secret-0123456789abcdef")
set(FACECAST_FUZZ_NOW 1800000000)
set(facecast_handshake_sources
  ${PROJECT_SOURCE_DIR}/server/src/handshake.cc
  ${PROJECT_SOURCE_DIR}/server/net/src/auth.cc)
set(facecast_handshake_includes
  ${PROJECT_SOURCE_DIR}/server/net/include ${PROJECT_SOURCE_DIR}/server/src)
set(facecast_handshake_definitions
  FACECAST_FUZZ_SECRET="${FACECAST_FUZZ_SECRET}" FACECAST_FUZZ_NOW=${FACECAST_FUZZ_NOW})
add_library(facecast_fuzz_handshake STATIC ${facecast_handshake_sources}
  ${PROJECT_SOURCE_DIR}/codec/src/framing.cc)
target_include_directories(facecast_fuzz_handshake PUBLIC ${facecast_handshake_includes}
  ${PROJECT_SOURCE_DIR}/codec/include ${PROJECT_SOURCE_DIR}/capture/data_model/include)
# framing.h reaches the model headers, which need Eigen (header-only).
target_link_libraries(facecast_fuzz_handshake PUBLIC facecast::proto Eigen3::Eigen
  PRIVATE OpenSSL::Crypto)
target_compile_definitions(facecast_fuzz_handshake PUBLIC ${facecast_handshake_definitions})
facecast_target_defaults(facecast_fuzz_handshake)
add_executable(fuzz_handshake_replay fuzz_handshake.cc replay_main.cc)
target_link_libraries(fuzz_handshake_replay PRIVATE facecast_fuzz_handshake)
facecast_target_defaults(fuzz_handshake_replay)
add_test(NAME fuzz_handshake_replay
         COMMAND fuzz_handshake_replay ${CMAKE_CURRENT_SOURCE_DIR}/corpus/handshake)
set_tests_properties(fuzz_handshake_replay PROPERTIES TIMEOUT 120)
if(FACECAST_FUZZ)
  add_executable(fuzz_handshake fuzz_handshake.cc)
  target_link_libraries(fuzz_handshake PRIVATE facecast_fuzz_handshake)
  facecast_target_defaults(fuzz_handshake)
  target_compile_options(fuzz_handshake PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_handshake PRIVATE -fsanitize=fuzzer)
endif()

add_executable(facecast_make_corpus make_corpus.cc ${facecast_handshake_sources})
target_include_directories(facecast_make_corpus PRIVATE ${facecast_handshake_includes}
  ${PROJECT_SOURCE_DIR}/codec/src)
target_compile_definitions(facecast_make_corpus PRIVATE ${facecast_handshake_definitions})
target_link_libraries(facecast_make_corpus PRIVATE facecast::codec facecast::capture
  OpenSSL::Crypto)
facecast_target_defaults(facecast_make_corpus)
