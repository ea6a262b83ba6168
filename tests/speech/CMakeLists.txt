# Tests of the speech front-end (thesis §6.1): Table 6.1 visemes, audio I/O, espeak-ng ground
# truth, PocketSphinx alignment/recognition and bad input.
facecast_add_test(speech_test
  SOURCES viseme_test.cc audio_test.cc espeak_test.cc
  LIBS facecast::capture)
