add_executable(jwm jwm.cpp)
target_link_libraries(jwm PRIVATE CLI11::CLI11)  # the floors below it: cmake/floors.cmake
