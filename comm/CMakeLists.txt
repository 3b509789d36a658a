add_library(jwm_comm comm.cpp)
target_link_libraries(jwm_comm PUBLIC jwm_model MPI::MPI_C)
