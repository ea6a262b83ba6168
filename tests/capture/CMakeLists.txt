# Tests of facecast::capture: the data model (geometry, 24-bit packing), the procedural head
# and sequence folders.
facecast_add_test(capture_maps_test SOURCES maps_test.cc LIBS facecast::capture)
facecast_add_test(capture_geometry_test SOURCES geometry_test.cc LIBS facecast::capture)
facecast_add_test(capture_procedural_head_test SOURCES procedural_head_test.cc
  LIBS facecast::capture)
facecast_add_test(capture_sequence_test SOURCES sequence_test.cc LIBS facecast::capture)
