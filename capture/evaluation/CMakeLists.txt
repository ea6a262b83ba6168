# facecast::eval — evaluations as a library: each runs a piece of the system against ground
# truth and returns a Report (report.h) that the CLI prints as text or JSON and tests check.
# It sits above capture and codec (the chain evaluation uses both).
add_library(facecast_eval STATIC
  src/report.cc
  src/chain.cc)
add_library(facecast::eval ALIAS facecast_eval)
target_include_directories(facecast_eval PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(facecast_eval PUBLIC facecast::capture facecast::codec facecast::model)
facecast_target_defaults(facecast_eval)
