# jwm_trainer: data-parallel predictor training over MPI (may include eval/: evaluation ranks beside training).
file(GLOB JWM_TRAINER_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(jwm_trainer ${JWM_TRAINER_SRCS})
target_link_libraries(jwm_trainer PUBLIC fmt::fmt CLI11::CLI11 yaml-cpp)
