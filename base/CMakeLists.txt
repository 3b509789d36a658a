# jwm_base: the ground floor — check macros, RNG (SplitMix64), rank statistics, fp32<->bf16/fp16, SHA-256, progress bar, stop-signal routing,
# child processes (subprocess_capture), file identity and the checked open (file_identity), atomic publication (file_atomic).
# Includes nothing of ours; every other library may include it (the floors: cmake/floors.cmake).
file(GLOB JWM_BASE_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(jwm_base ${JWM_BASE_SRCS})
target_link_libraries(jwm_base PUBLIC fmt::fmt Threads::Threads)
