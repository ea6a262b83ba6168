# Speech (thesis ch. 6): phonemes and visemes (Table 6.1), phoneme alignment/recognition with
# PocketSphinx, espeak-ng ground truth, and visual speech synthesis from viseme libraries.
# Included by capture/CMakeLists.txt.
target_sources(facecast_capture PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/viseme.cc)
