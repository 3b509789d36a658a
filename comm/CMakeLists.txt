add_library(jwm_comm comm.cpp grad_reduce.cpp)
target_link_libraries(jwm_comm PUBLIC jwm_model MPI::MPI_C)
