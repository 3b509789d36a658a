# jwm_comm: the one home of MPI protocol (Comm: collectives, point-to-point, cross-rank error agreement).
add_library(jwm_comm comm.cpp)
target_link_libraries(jwm_comm PUBLIC jwm_base MPI::MPI_C)
