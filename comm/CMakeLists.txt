# jwm_comm: MPI behind Comm (typed collectives, the overlapped gradient all-reduce); depends on jwm_base only.
add_library(jwm_comm comm.cpp grad_reduce.cpp)
target_link_libraries(jwm_comm PUBLIC jwm_base MPI::MPI_C)
