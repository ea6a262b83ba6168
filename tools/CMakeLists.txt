# The facecast command-line program: thin subcommands over the libraries.
add_library(facecast_tools_common STATIC
  src/args.cc
  src/pipeline.cc
  src/head_options.cc
  src/encoder_flags.cc)
target_include_directories(facecast_tools_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(facecast_tools_common PUBLIC facecast::codec facecast::capture)
facecast_target_defaults(facecast_tools_common)

add_executable(facecast
  src/main.cc
  src/cmd_demo.cc
  src/cmd_synth.cc
  src/cmd_encode.cc
  src/cmd_decode.cc
  src/cmd_inspect.cc
  src/cmd_transcode.cc
  src/cmd_conformance.cc
  src/cmd_bench.cc
  src/cmd_bench_rd.cc
  src/rd_sequences.cc
  src/capture_tools.cc
  src/cmd_capture.cc
  src/cmd_calibrate.cc
  src/cmd_stereo.cc
  src/cmd_bench_capture.cc
  src/cmd_eval_capture.cc
  src/cmd_eval.cc
  src/registration_tools.cc
  src/cmd_eval_registration.cc
  src/cmd_bench_registration.cc
  src/analysis_tools.cc
  src/cmd_eval_filter.cc
  src/cmd_eval_alignment.cc
  src/cmd_bench_filter_align.cc
  src/cmd_archive_analysis.cc
  src/cmd_phonemes.cc
  src/speech_tools.cc
  src/cmd_speak.cc
  src/cmd_eval_speech.cc
  src/cmd_eval_chain.cc
  src/cmd_bench_speak.cc
  src/cmd_bench_seek.cc
  src/cmd_bench_mask.cc)
target_link_libraries(facecast PRIVATE facecast_tools_common facecast::eval OpenSSL::Crypto
  facecast::opencv)
facecast_target_defaults(facecast)

if(FACECAST_NETWORK)
  # The live-stream client commands live in the common library so that the client tests
  # can run them in-process (tests/client).
  target_sources(facecast_tools_common PRIVATE
    src/net_flags.cc
    src/cmd_token.cc
    src/cmd_publish.cc
    src/cmd_subscribe.cc)
  target_link_libraries(facecast_tools_common PRIVATE facecast::client facecast::net)
  target_sources(facecast PRIVATE src/cmd_loadtest.cc)
  target_link_libraries(facecast PRIVATE facecast::server)
  target_compile_definitions(facecast PRIVATE FACECAST_HAVE_CLIENT)
endif()
