# jwm_envs: the simulators (Wall, PointMaze, Push-T, tabletop arm) behind Env, and their DataPolicy.
# A leaf on jwm_base (cmake/floors.cmake): no MPI, no datasets, no model — the compiler enforces it.
file(GLOB JWM_ENVS_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(jwm_envs ${JWM_ENVS_SRCS})
find_package(mujoco REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
find_library(CHIPMUNK_LIB chipmunk REQUIRED)
target_link_libraries(jwm_envs PUBLIC mujoco::mujoco PkgConfig::OSMESA ${CHIPMUNK_LIB} opencv_imgproc fmt::fmt)
target_include_directories(jwm_envs PUBLIC ${OpenCV_INCLUDE_DIRS})
