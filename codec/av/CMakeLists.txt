# facecast::av — the internal FFmpeg helpers (RAII owners of FFmpeg handles, errors as Status,
# demuxing from memory) that the codec and capture's speech code share.
add_library(facecast_av STATIC src/ffmpeg.cc)
add_library(facecast::av ALIAS facecast_av)
target_include_directories(facecast_av PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(facecast_av PUBLIC facecast::model PkgConfig::FFMPEG)
facecast_target_defaults(facecast_av)
