# Tests of facecast::capture's procedural head.
facecast_add_test(capture_procedural_head_test SOURCES procedural_head_test.cc
  LIBS facecast::capture)
