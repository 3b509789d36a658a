# jwm_data: trajectory datasets, DROID import, feature cache, training slices and loader.
file(GLOB JWM_DATA_SRCS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
add_library(jwm_data ${JWM_DATA_SRCS})
# HDF5 is PUBLIC: data/hdf5_util.h (the one place that includes <hdf5.h>) is used by eval/ and bench/ too.
target_link_libraries(jwm_data PUBLIC hdf5::hdf5 ${OpenCV_LIBS} fmt::fmt CLI11::CLI11
                                      nlohmann_json::nlohmann_json yaml-cpp Threads::Threads)
target_include_directories(jwm_data PUBLIC ${OpenCV_INCLUDE_DIRS})
