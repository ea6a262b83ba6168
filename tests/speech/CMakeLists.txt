# Tests of the speech front-end (thesis §6.1): Table 6.1 visemes, audio I/O, espeak-ng ground
# truth, PocketSphinx alignment/recognition and bad input.
facecast_add_test(speech_test
  SOURCES viseme_test.cc audio_test.cc espeak_test.cc phonemes_test.cc
  LIBS facecast::capture)
# Accuracy bounds with margin over what was measured (docs/speech.md): thesis sentence aligned
# 17.6 ms mean start error, viseme accuracy 0.64; "Please give me a tip." recognised 0.52.
target_compile_definitions(speech_test PRIVATE
  ALIGN_ERROR_BOUND_MS=30.0 ALIGN_VISEME_BOUND=0.55 RECOGNITION_VISEME_BOUND=0.35)
if(TARGET facecast)
  add_test(NAME speech_cli COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.sh $<TARGET_FILE:facecast>)
  set_tests_properties(speech_cli PROPERTIES TIMEOUT 300)
endif()
