# Tests of visual speech synthesis (thesis §6.2-6.3): the viseme-driven procedural head, the
# viseme library and its file format, eq. 6.1-6.4 synthesis and the viseme-mode packets.
facecast_add_test(synthesis_head_test SOURCES viseme_head_test.cc LIBS facecast::capture)
facecast_add_test(synthesis_library_test SOURCES viseme_library_test.cc LIBS facecast::capture)
facecast_add_test(synthesis_blend_test SOURCES speech_synthesis_test.cc LIBS facecast::capture)
if(TARGET facecast)
  add_test(NAME synthesis_cli COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/speak_cli_test.sh $<TARGET_FILE:facecast>)
  set_tests_properties(synthesis_cli PROPERTIES TIMEOUT 300)
endif()
