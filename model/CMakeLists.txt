# jwm_model: layers, predictor, frozen encoders, matmul (oneDNN), safetensors, `jwm model-info`. Depends on jwm_base only.
file(GLOB JWM_MODEL_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(jwm_model ${JWM_MODEL_SRCS})
# oneDNN stays inside model/ (no header of ours includes it); the floors it builds on: cmake/floors.cmake.
target_link_libraries(jwm_model PRIVATE DNNL::dnnl)
target_link_libraries(jwm_model PUBLIC fmt::fmt nlohmann_json::nlohmann_json yaml-cpp CLI11::CLI11 OpenMP::OpenMP_CXX)
target_compile_options(jwm_model PRIVATE -fno-math-errno)
