cmake_minimum_required(VERSION 3.25)
project(jwm LANGUAGES C CXX)

# jwm: CPU-only JEPA world models (training over MPI, CEM planning).
# Libraries, one per top-level folder (eval/envs/ is its own leaf), dependencies point one way:
#   jwm_base (base/: check macros, SplitMix64/seed mixer, fp32<->bf16/fp16, sha256, progress bar; includes nothing of ours)
#   <- jwm_model, jwm_comm (independent of each other)  <- jwm_data
#   <- jwm_envs (eval/envs/: simulators, Env + DataPolicy; no MPI, no data/, no model/ beyond base)
#   <- jwm_eval (eval/: dataset generation in eval/datagen/, planning in eval/plan/)
#   <- jwm_trainer (trainer/ may include eval/: evaluation ranks beside training)  <- jwm_bench  <- tools/ (jwm executable)
# A library includes only headers of libraries below it; scripts/check-layering.sh enforces this (ctest: layering).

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
  include_directories(${CMAKE_SOURCE_DIR})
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

include_directories(${CMAKE_SOURCE_DIR})

add_subdirectory(base)
add_subdirectory(model)
add_subdirectory(comm)
add_subdirectory(data)
add_subdirectory(eval)
add_subdirectory(trainer)
add_subdirectory(bench)
add_subdirectory(tools)

if(JWM_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
  add_subdirectory(tests)
endif()
