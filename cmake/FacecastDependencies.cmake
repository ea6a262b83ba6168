# Every dependency comes from Debian 12 packages (scripts/install-deps.sh installs them).
find_package(PkgConfig REQUIRED)
pkg_check_modules(FFMPEG REQUIRED IMPORTED_TARGET libavformat libavcodec libavutil libswscale
                  libswresample)
# Audio and speech (thesis ch. 6): Opus audio track, PocketSphinx phoneme alignment with the
# en-us acoustic model, espeak-ng synthetic speech with its own phoneme events.
pkg_check_modules(OPUS REQUIRED IMPORTED_TARGET opus)
# Debian's sphinxbase.pc names /usr/include/sphinxbase, which the package does not ship;
# wrap the libraries in a target of our own with only the include folders that exist.
pkg_check_modules(POCKETSPHINX REQUIRED pocketsphinx sphinxbase)
add_library(facecast_pocketsphinx INTERFACE)
add_library(PkgConfig::POCKETSPHINX ALIAS facecast_pocketsphinx)
foreach(dir ${POCKETSPHINX_INCLUDE_DIRS})
  if(EXISTS ${dir})
    target_include_directories(facecast_pocketsphinx SYSTEM INTERFACE ${dir})
  endif()
endforeach()
foreach(lib ${POCKETSPHINX_LIBRARIES})
  find_library(FACECAST_SPHINX_${lib}_LIBRARY ${lib} HINTS ${POCKETSPHINX_LIBRARY_DIRS} REQUIRED)
  target_link_libraries(facecast_pocketsphinx INTERFACE ${FACECAST_SPHINX_${lib}_LIBRARY})
endforeach()
pkg_check_modules(ESPEAK_NG REQUIRED IMPORTED_TARGET espeak-ng)
pkg_get_variable(FACECAST_POCKETSPHINX_MODELDIR pocketsphinx modeldir)
find_package(Protobuf REQUIRED)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(draco REQUIRED CONFIG)
find_package(Boost 1.74 REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(Threads REQUIRED)
find_package(PNG REQUIRED)
find_package(ZLIB REQUIRED)

# Debian splits OpenCV into per-module -dev packages that ship no CMake config; find the
# modules we use directly and wrap them in one imported target.
find_path(FACECAST_OPENCV_INCLUDE_DIR opencv2/core.hpp PATH_SUFFIXES opencv4 REQUIRED)
add_library(facecast_opencv INTERFACE)
add_library(facecast::opencv ALIAS facecast_opencv)
target_include_directories(facecast_opencv SYSTEM INTERFACE ${FACECAST_OPENCV_INCLUDE_DIR})
foreach(module core imgproc imgcodecs calib3d video)
  find_library(FACECAST_OPENCV_${module}_LIBRARY opencv_${module} REQUIRED)
  target_link_libraries(facecast_opencv INTERFACE ${FACECAST_OPENCV_${module}_LIBRARY})
endforeach()

if(BUILD_TESTING)
  find_package(GTest REQUIRED)
endif()
