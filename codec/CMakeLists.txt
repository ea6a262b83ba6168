# facecast::codec — stream header, encoder, decoder, Matroska archive, live framing,
# reference mesh triangulation, mesh writers (PLY/OBJ/Draco) and the preview renderer.
add_subdirectory(av)

add_library(facecast_codec STATIC
  src/options.cc
  src/frame_header.cc
  src/sequence.cc
  src/av_util.cc
  src/video_track.cc
  src/pictures.cc
  src/yuv_to_rgb.cc
  src/experiments.cc
  src/bilevel_mask.cc
  src/encoder.cc
  src/decoder.cc
  src/audio.cc
  src/archive.cc
  src/framing.cc
  src/triangulate.cc
  src/mesh_io.cc
  src/draco_io.cc
  src/render.cc)
add_library(facecast::codec ALIAS facecast_codec)
target_include_directories(facecast_codec PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(facecast_codec
  PUBLIC facecast::model facecast::proto
  PRIVATE facecast::av PkgConfig::FFMPEG draco::draco facecast::opencv ZLIB::ZLIB)
facecast_target_defaults(facecast_codec)
