# jwm_bench: `jwm bench ...` — speed/memory figures as ratios against references measured in the same run.
file(GLOB JWM_BENCH_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(jwm_bench ${JWM_BENCH_SRCS})
target_link_libraries(jwm_bench PUBLIC CLI11::CLI11 nlohmann_json::nlohmann_json)
target_compile_definitions(jwm_bench PRIVATE JWM_SOURCE_DIR_DEFAULT="${CMAKE_SOURCE_DIR}")
