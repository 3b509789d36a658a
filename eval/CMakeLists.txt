# jwm_eval: simulated environments (envs/), dataset generation, planning and evaluation (plan/).
file(GLOB JWM_EVAL_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/envs/*.cpp
     ${CMAKE_CURRENT_SOURCE_DIR}/plan/*.cpp)
add_library(jwm_eval ${JWM_EVAL_SRCS})
find_package(mujoco REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(OSMESA REQUIRED IMPORTED_TARGET osmesa)
find_library(CHIPMUNK_LIB chipmunk REQUIRED)
target_link_libraries(jwm_eval PUBLIC jwm_data jwm_comm jwm_model mujoco::mujoco PkgConfig::OSMESA ${CHIPMUNK_LIB}
                                      ${OpenCV_LIBS} fmt::fmt CLI11::CLI11)
target_include_directories(jwm_eval PUBLIC ${OpenCV_INCLUDE_DIRS})
