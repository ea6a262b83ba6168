# Speech (thesis ch. 6): phonemes and visemes (Table 6.1), audio I/O (libavformat +
# libswresample), espeak-ng ground truth, phoneme alignment/recognition with PocketSphinx.
# Included by capture/CMakeLists.txt.
target_sources(facecast_capture PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/viseme.cc
  ${CMAKE_CURRENT_LIST_DIR}/audio.cc
  ${CMAKE_CURRENT_LIST_DIR}/espeak.cc)
target_link_libraries(facecast_capture PRIVATE PkgConfig::FFMPEG PkgConfig::ESPEAK_NG)
