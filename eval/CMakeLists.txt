# jwm_eval: dataset generation (datagen/), env replay, planning and evaluation (plan/), state probes (probe/) over the simulators
# of jwm_envs (envs/, its own leaf library).
add_subdirectory(envs)
file(GLOB JWM_EVAL_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/datagen/*.cpp
                                          ${CMAKE_CURRENT_SOURCE_DIR}/plan/*.cpp ${CMAKE_CURRENT_SOURCE_DIR}/probe/*.cpp)
add_library(jwm_eval ${JWM_EVAL_SRCS})
target_link_libraries(jwm_eval PUBLIC ${OpenCV_LIBS} fmt::fmt CLI11::CLI11)
target_link_libraries(jwm_eval PRIVATE Eigen3::Eigen)  # the probes' ridge solver (probe/readout.cpp)
target_include_directories(jwm_eval PUBLIC ${OpenCV_INCLUDE_DIRS})
