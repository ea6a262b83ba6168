# Tests of the reconstruction core (thesis ch. 3-4): rig simulator, calibration, stereo,
# triangulation, ellipsoidal mapping, fusion, hole filling and the per-frame pipeline.
# Reduced image resolutions keep the suite fast.
facecast_add_test(reconstruction_rig_test SOURCES rig_test.cc LIBS facecast::capture)
facecast_add_test(reconstruction_stereo_test SOURCES stereo_test.cc LIBS facecast::capture)
facecast_add_test(reconstruction_pipeline_test SOURCES pipeline_test.cc LIBS facecast::capture)
facecast_add_test(reconstruction_capture_session_test SOURCES capture_session_test.cc
  LIBS facecast::capture)
add_test(NAME reconstruction_capture_cli
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/capture_cli_test.sh $<TARGET_FILE:facecast>)
set_tests_properties(reconstruction_capture_cli PROPERTIES TIMEOUT 300)
# The thesis's matching steps switched off one at a time on crafted pairs.
facecast_add_test(reconstruction_stereo_steps_test SOURCES stereo_steps_test.cc
  LIBS facecast::capture)
# A real photograph pair with ground truth (Middlebury Aloe from Debian's opencv-doc).
set(FACECAST_OPENCV_SAMPLES "/usr/share/doc/opencv-doc/examples/data" CACHE PATH
  "OpenCV sample data (Debian opencv-doc): the Aloe stereo pair with ground truth")
facecast_add_test(reconstruction_stereo_photo_test SOURCES stereo_photo_test.cc
  LIBS facecast::capture)
target_compile_definitions(reconstruction_stereo_photo_test PRIVATE
  FACECAST_OPENCV_SAMPLES="${FACECAST_OPENCV_SAMPLES}")
facecast_add_test(reconstruction_texture_mask_test SOURCES texture_mask_test.cc
  LIBS facecast::capture)
