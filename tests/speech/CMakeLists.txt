# Tests of the speech front-end (thesis §6.1): Table 6.1 visemes, audio I/O, espeak-ng ground
# truth, PocketSphinx alignment/recognition and bad input.
facecast_add_test(speech_test
  SOURCES viseme_test.cc audio_test.cc espeak_test.cc phonemes_test.cc
  LIBS facecast::capture)
# Accuracy bounds measured with `facecast eval phonemes` (docs/speech.md), with margin.
target_compile_definitions(speech_test PRIVATE
  ALIGN_ERROR_BOUND_MS=45.0 ALIGN_VISEME_BOUND=0.45 RECOGNITION_VISEME_BOUND=0.2)
