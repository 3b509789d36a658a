# jwm_comm: the one home of MPI protocol (Comm: collectives, point-to-point, cross-rank error agreement, the
# gradient all-reduce overlapped with the backward); depends on jwm_base only.
add_library(jwm_comm comm.cpp grad_reduce.cpp)
target_link_libraries(jwm_comm PUBLIC jwm_base MPI::MPI_C)
