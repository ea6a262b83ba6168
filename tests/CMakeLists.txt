# GoogleTest suites per module, integration tests, conformance vectors and fuzz targets.
# Data-dependent tests find ../shared/data/faces through FACECAST_SHARED_DATA and skip with
# a message when it is absent.
include(GoogleTest)
get_filename_component(FACECAST_SHARED_DATA_DEFAULT "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
set(FACECAST_SHARED_DATA "${FACECAST_SHARED_DATA_DEFAULT}" CACHE PATH "Folder holding faces/")

# facecast_add_test(name SOURCES ... LIBS ...)
function(facecast_add_test name)
  cmake_parse_arguments(ARG "" "" "SOURCES;LIBS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest GTest::gtest_main GTest::gmock)
  target_compile_definitions(${name} PRIVATE
    FACECAST_SHARED_DATA="${FACECAST_SHARED_DATA}"
    FACECAST_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FACECAST_BINARY_DIR="${PROJECT_BINARY_DIR}")
  facecast_target_defaults(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 600)
endfunction()

set(facecast_test_suites model capture codec reconstruction analysis speech synthesis eval integration conformance fuzz)
if(FACECAST_NETWORK)
  list(APPEND facecast_test_suites server client)
endif()
foreach(suite ${facecast_test_suites})
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${suite}/CMakeLists.txt)
    add_subdirectory(${suite})
  endif()
endforeach()
