# The committed test vectors must decode to their recorded md5s; a tampered manifest must fail.
add_test(NAME conformance_vectors
  COMMAND facecast conformance ${CMAKE_CURRENT_SOURCE_DIR}/vectors)
add_test(NAME conformance_detects_mismatch
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/mismatch_test.sh $<TARGET_FILE:facecast>
          ${CMAKE_CURRENT_SOURCE_DIR}/vectors)
