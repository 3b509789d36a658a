add_executable(jwm jwm.cpp)
target_link_libraries(jwm PRIVATE jwm_bench jwm_trainer jwm_eval jwm_data jwm_comm jwm_model CLI11::CLI11)
