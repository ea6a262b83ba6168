# End-to-end checks of the facecast program: the main job, the CLI on good and bad input.
add_test(NAME cli_end_to_end
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/cli_test.sh $<TARGET_FILE:facecast>)
set_tests_properties(cli_end_to_end PROPERTIES TIMEOUT 600)
