# tests/fuzz: libFuzzer harnesses (configured only with -DJWM_FUZZ=ON, see scripts/fuzz.sh). Each harness links
# the few sources of the reader it fuzzes, compiled with -fsanitize=fuzzer-no-link,address,undefined, so the
# sanitized build is minutes, not the whole project; system libraries (HDF5, yaml-cpp) are not instrumented.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "JWM_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++ -DCMAKE_C_COMPILER=clang")
endif()
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(fmt REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(nlohmann_json REQUIRED)

set(JWM_FUZZ_SAN -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g -O1 -UNDEBUG)
# Ground floor + the readers, one sanitized static library.
set(JWM_FUZZ_SRCS
    base/digest64.cpp base/file_atomic.cpp base/file_identity.cpp base/rng.cpp base/sha256.cpp base/size_check.cpp
    model/safetensors.cpp model/config.cpp model/config_fields.cpp model/precision.cpp comm/reduce_progress.cpp
    data/hdf5_util.cpp data/trajectory.cpp data/feature_cache.cpp data/slices.cpp
    trainer/run_config.cpp trainer/run_dir.cpp
    eval/actions_csv.cpp eval/plan/episode_record.cpp)
list(TRANSFORM JWM_FUZZ_SRCS PREPEND ${CMAKE_SOURCE_DIR}/)
add_library(jwm_fuzz_readers STATIC ${JWM_FUZZ_SRCS})
target_compile_options(jwm_fuzz_readers PUBLIC ${JWM_FUZZ_SAN} PRIVATE -fsanitize=fuzzer-no-link)
target_link_options(jwm_fuzz_readers PUBLIC -fsanitize=address,undefined)
target_link_libraries(jwm_fuzz_readers PUBLIC hdf5::hdf5 fmt::fmt yaml-cpp nlohmann_json::nlohmann_json)
# the HDF5 edit harnesses take their base files from the *_file harnesses' seed corpus (tests/fuzz/fuzz_hdf5_edit.h)
target_compile_definitions(jwm_fuzz_readers PUBLIC JWM_SOURCE_DIR="${CMAKE_SOURCE_DIR}")

add_custom_target(fuzz_all)
foreach(h safetensors trajectory feature_cache trajectory_file feature_cache_file model_config run_config actions_csv
          eval_records run_dir)
  add_executable(fuzz_${h} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_${h}.cpp)
  target_compile_options(fuzz_${h} PRIVATE -fsanitize=fuzzer)
  target_link_options(fuzz_${h} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(fuzz_${h} PRIVATE jwm_fuzz_readers)
  set_target_properties(fuzz_${h} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
  add_dependencies(fuzz_all fuzz_${h})
endforeach()
