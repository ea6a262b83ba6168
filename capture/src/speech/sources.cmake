# Speech (thesis ch. 6): phonemes and visemes (Table 6.1), audio I/O (libavformat +
# libswresample), espeak-ng ground truth, phoneme alignment/recognition with PocketSphinx.
# Included by capture/CMakeLists.txt.
target_sources(facecast_capture PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/viseme.cc
  ${CMAKE_CURRENT_LIST_DIR}/audio.cc
  ${CMAKE_CURRENT_LIST_DIR}/espeak.cc
  ${CMAKE_CURRENT_LIST_DIR}/phonemes.cc)
target_link_libraries(facecast_capture PRIVATE facecast::av PkgConfig::FFMPEG PkgConfig::ESPEAK_NG)
# Debian's sphinxbase.pc names /usr/include/sphinxbase, which the package does not ship
# (its headers are under the multiarch folder), and CMake refuses an imported target with a
# missing include folder; so PocketSphinx is linked from the pkg-config variables instead.
set(facecast_sphinx_include_dirs)
foreach(dir IN LISTS POCKETSPHINX_INCLUDE_DIRS)
  if(EXISTS "${dir}")
    list(APPEND facecast_sphinx_include_dirs "${dir}")
  endif()
endforeach()
target_include_directories(facecast_capture SYSTEM PRIVATE ${facecast_sphinx_include_dirs})
target_link_libraries(facecast_capture PRIVATE ${POCKETSPHINX_LINK_LIBRARIES})
