# Tests of the spatio-temporal analysis (thesis ch. 5): registration, filtering, alignment.
facecast_add_test(analysis_registration_test SOURCES registration_test.cc LIBS facecast::capture)
facecast_add_test(analysis_flow_test SOURCES flow_test.cc LIBS facecast::capture)
facecast_add_test(analysis_filtering_test SOURCES filtering_test.cc LIBS facecast::capture)
facecast_add_test(analysis_denoise_test SOURCES denoise_test.cc LIBS facecast::capture)
facecast_add_test(analysis_alignment_test SOURCES alignment_test.cc LIBS facecast::capture)
facecast_add_test(analysis_online_registration_test SOURCES online_registration_test.cc LIBS facecast::capture)
add_test(NAME analysis_cli_test
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/analysis_cli_test.sh $<TARGET_FILE:facecast>)
set_tests_properties(analysis_cli_test PROPERTIES TIMEOUT 300)
add_test(NAME analysis_eval_filter_test
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/eval_filter_test.sh $<TARGET_FILE:facecast>)
set_tests_properties(analysis_eval_filter_test PROPERTIES TIMEOUT 600)
