cmake_minimum_required(VERSION 3.25)
project(jwm LANGUAGES C CXX)

# jwm: CPU-only JEPA world models (training over MPI, CEM planning).
# Libraries, one per top-level folder (eval/envs/ is its own leaf); the order they build on each other (the
# floors) is stated once, in cmake/floors.cmake, which gives each its include interface and its links to the
# floors below: a library can include only headers of itself and the floors below it, and the compiler
# enforces it (an upward #include is not found). scripts/check-layering.sh (ctest: layering) checks the rest.

option(JWM_BUILD_TESTS "Build the GoogleTest suites" ON)
option(JWM_NATIVE "Compile for this machine's ISA (-march=native)" ON)
option(JWM_FUZZ "Configure only the libFuzzer harnesses of tests/fuzz (clang, ASan+UBSan; scripts/fuzz.sh)" OFF)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "" FORCE)
endif()
add_compile_options(-Wall -Wextra -Wno-unused-parameter)
if(JWM_NATIVE)
  add_compile_options(-march=native)
endif()

if(JWM_FUZZ)  # a separate build tree (build-fuzz/): nothing else is configured, the normal build is untouched
  include_directories(${CMAKE_SOURCE_DIR})  # the harnesses compile the sources they fuzz into one target each
  add_subdirectory(tests/fuzz)
  return()
endif()

find_package(MPI REQUIRED COMPONENTS C)
find_package(dnnl REQUIRED)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(OpenCV REQUIRED COMPONENTS core imgproc videoio imgcodecs)
find_package(fmt REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)

# No global include directory: each floor's include directory is ${CMAKE_BINARY_DIR}/include/<floor>, holding
# one link, <folder> -> the source folder, so `#include "<folder>/x.h"` resolves only where the floor is visible.
function(jwm_floor name folder)
  set(dir ${CMAKE_BINARY_DIR}/include/${name})
  get_filename_component(parent ${dir}/${folder} DIRECTORY)
  file(MAKE_DIRECTORY ${parent})
  file(CREATE_LINK ${CMAKE_SOURCE_DIR}/${folder} ${dir}/${folder} SYMBOLIC)  # replaces a stale one
  if(name STREQUAL "tools")  # the executable: nothing builds on it
    target_include_directories(jwm PRIVATE ${dir})
    foreach(below ${ARGN})
      target_link_libraries(jwm PRIVATE jwm_${below})
    endforeach()
    return()
  endif()
  target_include_directories(jwm_${name} PUBLIC ${dir})
  foreach(below ${ARGN})
    target_link_libraries(jwm_${name} PUBLIC jwm_${below})
  endforeach()
endfunction()

add_subdirectory(base)
add_subdirectory(model)
add_subdirectory(comm)
add_subdirectory(data)
add_subdirectory(eval)
add_subdirectory(trainer)
add_subdirectory(bench)
add_subdirectory(tools)
include(cmake/floors.cmake)

if(JWM_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()
