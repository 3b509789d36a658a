# jwm_comm: the one home of MPI protocol (Comm: collectives, point-to-point, cross-rank error agreement, the
# gradient all-reduce overlapped with the backward); depends on jwm_base only.
# MPI is PRIVATE: <mpi.h> is not on any other library's include path (comm/comm.h shows no MPI type).
add_library(jwm_comm comm.cpp grad_reduce.cpp reduce_progress.cpp)
target_link_libraries(jwm_comm PRIVATE MPI::MPI_C)
