# The committed test vectors must decode to their recorded md5s; a tampered manifest must fail.
add_test(NAME conformance_vectors
  COMMAND facecast conformance ${CMAKE_CURRENT_SOURCE_DIR}/vectors)
add_test(NAME conformance_detects_mismatch
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mismatch_test.sh $<TARGET_FILE:facecast>
          ${CMAKE_CURRENT_SOURCE_DIR}/vectors)

# docs/format.md checked mechanically: its §5 field tables against stream.proto, and the
# vectors' figures recomputed from §13's definitions by a decoder outside facecast (the
# ffmpeg program and plain Python).
find_program(FACECAST_PYTHON3 python3)
find_program(FACECAST_FFMPEG ffmpeg)
find_program(FACECAST_FFPROBE ffprobe)
if(FACECAST_PYTHON3)
  add_test(NAME format_spec_tables
    COMMAND ${FACECAST_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/spec_tables_test.py
            ${PROJECT_SOURCE_DIR}/docs/format.md
            ${PROJECT_SOURCE_DIR}/proto/facecast/proto/stream.proto)
  if(FACECAST_FFMPEG AND FACECAST_FFPROBE)
    add_test(NAME conformance_independent
      COMMAND ${FACECAST_PYTHON3} ${CMAKE_CURRENT_SOURCE_DIR}/independent_check.py
              ${CMAKE_CURRENT_SOURCE_DIR}/vectors)
    set_tests_properties(conformance_independent PROPERTIES TIMEOUT 600)
  else()
    message(STATUS "ffmpeg/ffprobe not found: conformance_independent is not registered")
  endif()
else()
  message(STATUS "python3 not found: format_spec_tables and conformance_independent are "
                 "not registered")
endif()
