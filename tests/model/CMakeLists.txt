# Tests of facecast::model: geometry, maps and the 24-bit packing, the mesh readers.
facecast_add_test(model_maps_test SOURCES maps_test.cc LIBS facecast::model)
facecast_add_test(model_geometry_test SOURCES geometry_test.cc LIBS facecast::model)
facecast_add_test(model_mesh_test SOURCES mesh_test.cc LIBS facecast::model)
facecast_add_test(model_metrics_test SOURCES metrics_test.cc LIBS facecast::model)
