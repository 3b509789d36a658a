# One test executable per test file, mirroring the source tree: tests/<dir>/test_<name>.cpp
# links the library of <dir> (and what it depends on); target <dir with / as _>_test_<name>.
# Asserts stay on in tests.
# The tests' own helpers (tests/test_util.h, tests/model/*_util.h): an include directory beside their library's,
# exposing tests/ only (a test sees its library's floors and these, like a source of that library).
add_library(jwm_test_support INTERFACE)
file(MAKE_DIRECTORY ${CMAKE_BINARY_DIR}/include/tests)
file(CREATE_LINK ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_BINARY_DIR}/include/tests/tests SYMBOLIC)
target_include_directories(jwm_test_support INTERFACE ${CMAKE_BINARY_DIR}/include/tests)

# Sets out_targets to one executable per tests/<dir>/<pattern> file, linked to the given libraries.
function(jwm_test_executables out_targets dir pattern)
  file(GLOB srcs CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/${pattern})
  string(REPLACE "/" "_" prefix ${dir})
  set(targets)
  foreach(src ${srcs})
    get_filename_component(name ${src} NAME_WE)
    set(target ${prefix}_${name})
    add_executable(${target} ${src})
    target_compile_options(${target} PRIVATE -UNDEBUG)
    target_link_libraries(${target} PRIVATE ${ARGN} jwm_test_support GTest::gtest)
    target_compile_definitions(${target} PRIVATE JWM_SOURCE_DIR="${CMAKE_SOURCE_DIR}")
    list(APPEND targets ${target})
  endforeach()
  set(${out_targets} ${targets} PARENT_SCOPE)
endfunction()

function(jwm_add_tests_in dir)
  jwm_test_executables(targets ${dir} "test_*.cpp" ${ARGN} GTest::gtest_main)
  foreach(target ${targets})
    gtest_discover_tests(${target} DISCOVERY_TIMEOUT 60 PROPERTIES ENVIRONMENT "JWM_SOURCE_DIR=${CMAKE_SOURCE_DIR}")
  endforeach()
endfunction()

jwm_add_tests_in(base    jwm_base)
jwm_add_tests_in(model   jwm_model)
jwm_add_tests_in(comm    jwm_comm)
jwm_add_tests_in(data    jwm_data)
jwm_add_tests_in(eval/envs    jwm_envs)
jwm_add_tests_in(eval         jwm_eval)
jwm_add_tests_in(eval/datagen jwm_eval)
jwm_add_tests_in(eval/plan    jwm_eval)
jwm_add_tests_in(eval/probe   jwm_eval)
jwm_add_tests_in(trainer      jwm_trainer)
jwm_add_tests_in(tools        jwm_data jwm_model)

# MPI tests: tests/<dir>/mpi_*.cpp run under mpirun with their own main(): -n 2, or each count after NP.
#   jwm_add_mpi_tests_in(<dir> <libraries...> [NP n...])   → test <target>_np<n> (NP last: it takes every argument after it)
function(jwm_add_mpi_tests_in dir)
  cmake_parse_arguments(ARG "" "" "NP" ${ARGN})
  if(NOT ARG_NP)
    set(ARG_NP 2)
  endif()
  jwm_test_executables(targets ${dir} "mpi_*.cpp" ${ARG_UNPARSED_ARGUMENTS})
  foreach(target ${targets})
    foreach(np ${ARG_NP})
      add_test(NAME ${target}_np${np} COMMAND ${MPIEXEC_EXECUTABLE} --oversubscribe -n ${np} $<TARGET_FILE:${target}>)
      set_tests_properties(${target}_np${np} PROPERTIES ENVIRONMENT
                           "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1;OMP_WAIT_POLICY=passive;JWM_SOURCE_DIR=${CMAKE_SOURCE_DIR}")
    endforeach()
  endforeach()
endfunction()
jwm_add_mpi_tests_in(comm jwm_comm MPI::MPI_C NP 1 2 3)  # MPI: the tests call it too (comm/mpi_detail.h)
jwm_add_mpi_tests_in(data    jwm_data)
jwm_add_mpi_tests_in(trainer jwm_trainer)
jwm_add_mpi_tests_in(eval/datagen jwm_eval)
jwm_add_mpi_tests_in(eval/plan    jwm_eval)

# The layering of cmake/floors.cmake: no library includes a header of a library above it.
add_test(NAME layering COMMAND bash ${CMAKE_SOURCE_DIR}/scripts/check-layering.sh ${CMAKE_SOURCE_DIR})
# ... and a planted upward include fails it in every form, and fails to compile (this build's compile commands)
add_test(NAME scripts_test_check_layering
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/scripts/test_check_layering.py ${CMAKE_SOURCE_DIR}
                 ${CMAKE_BINARY_DIR})
# the data-parallel step is also checked at 3 ranks (a rank count that does not divide the batch evenly in
# powers of two)
add_test(NAME trainer_mpi_train_step_np3 COMMAND ${MPIEXEC_EXECUTABLE} --oversubscribe -n 3 $<TARGET_FILE:trainer_mpi_train_step>)
set_tests_properties(trainer_mpi_train_step_np3 PROPERTIES ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1;OMP_NUM_THREADS=1;OMP_WAIT_POLICY=passive")

# CLI-level tests: tests/cli/*.sh run the built jwm binary (bad input, end to end).
file(GLOB cli_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cli/test_*.sh)
foreach(t ${cli_tests})
  get_filename_component(name ${t} NAME_WE)
  add_test(NAME cli_${name} COMMAND bash ${t} $<TARGET_FILE:jwm> ${CMAKE_SOURCE_DIR})
  # exit 77 = skipped (ctest lists it as "Skipped" with the script's reason); used only where a test truly cannot run
  set_tests_properties(cli_${name} PROPERTIES ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1"
                                              SKIP_RETURN_CODE 77)
  if(name STREQUAL "test_bench_train")  # asserts that the all-reduce overlaps: 2 ranks need the 2 cores to themselves
    set_tests_properties(cli_${name} PROPERTIES RUN_SERIAL TRUE)
  endif()
  if(name MATCHES "slurm")  # each starts its own Slurm daemons and runs multi-task jobs: one at a time, and slower
    set_tests_properties(cli_${name} PROPERTIES RESOURCE_LOCK slurm TIMEOUT 1800)
  endif()
endforeach()

# Cluster tests: tests/cluster/*.sh run jwm across network-namespace nodes on this machine (netns_cluster.sh,
# MPI over TCP on shaped veth links). They need root for the namespaces; exit 77 = skipped, naming what is missing.
file(GLOB cluster_tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cluster/test_*.sh)
foreach(t ${cluster_tests})
  get_filename_component(name ${t} NAME_WE)
  add_test(NAME cluster_${name} COMMAND bash ${t} $<TARGET_FILE:jwm> ${CMAKE_SOURCE_DIR})
  set_tests_properties(cluster_${name} PROPERTIES ENVIRONMENT "OMPI_ALLOW_RUN_AS_ROOT=1;OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1"
                                                  SKIP_RETURN_CODE 77 TIMEOUT 1200)
  if(name MATCHES "slurm")
    set_tests_properties(cluster_${name} PROPERTIES RESOURCE_LOCK slurm)
  endif()
endforeach()

# Provenance of the hard-coded Wall/PointMaze sampler and numpy fixtures: re-run the Python re-typing and
# require every number to match the C++ tests (a missing /usr/bin/python3 fails; it does not skip).
add_test(NAME reference_env_fixtures COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/reference/env_fixtures.py --check)
# Provenance of the PyTorch-derived Wall step rows and render checksums (test_env_wall.cpp): the torch 1.13
# transcription of DotWall.step / rendering must reproduce every number exactly.
add_test(NAME reference_wall_fixtures COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/reference/wall_fixtures.py --check)

# tools/convert_official.py's record-table reader under 10 000 random mutations of a real checkpoint's zip records
# and pickle (tests/tools/fuzz_convert_official.py): any exception but its one-line error, or an input over 5 s,
# fails. Python with torch is a hard dependency here as in tools_test_convert_official.
add_test(NAME tools_fuzz_convert_official
         COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/tools/fuzz_convert_official.py --inputs 10000)
set_tests_properties(tools_fuzz_convert_official PROPERTIES TIMEOUT 1500)
