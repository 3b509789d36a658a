# floors.cmake — the one statement of jwm's layering: each library (floor), its folder, and the floors it builds
# on directly. Bottom up; a library may include its own headers and those of every floor below it (the
# transitive closure of "builds on"), nothing else.
#
# Everything else follows from this table:
#   * the build (CMakeLists.txt includes this file after the targets exist): each library gets its own include
#     directory, exposing only its folder, and links PUBLIC to the floors it builds on, so a library sees the
#     headers of the floors below it and no others: an upward #include does not compile;
#   * scripts/check-layering.sh reads the table (`cmake -P cmake/floors.cmake`) for what the compiler cannot
#     see (a relative "../x.h" include, <mpi.h> / <hdf5.h> placement, tests/, one definition per name) and
#     checks the "may include" column of docs/architecture.md against it.
#
#   jwm_floor(<floor> <folder> [<floor it builds on>...])      target jwm_<floor>; tools is the `jwm` executable
if(CMAKE_SCRIPT_MODE_FILE)  # cmake -P: print "<floor> <folder> <builds on>..." per floor, to stdout
  function(jwm_floor name folder)
    string(REPLACE ";" " " below "${ARGN}")
    execute_process(COMMAND ${CMAKE_COMMAND} -E echo "${name} ${folder} ${below}")
  endfunction()
endif()

jwm_floor(base    base)
jwm_floor(model   model      base)
jwm_floor(comm    comm       base)
jwm_floor(data    data       model comm)
jwm_floor(envs    eval/envs  base)
jwm_floor(eval    eval       data envs)
jwm_floor(trainer trainer    eval)
jwm_floor(bench   bench      trainer)
jwm_floor(tools   tools      bench)
