// comm.h — the one handle through which jwm talks MPI. Passed explicitly as Comm&; no global MPI state.
// defines: jwm::MpiSession, jwm::Comm, MPI_CHECK
//
// A Comm wraps an MPI communicator (MPI_COMM_WORLD by default). Collectives are blocking and typed.
// See Note [Gradient average]: comm_allreduce_sum never scales; the caller divides by size() once.
#pragma once
// Only the C API is used: keep Open MPI's / MPICH's C++ bindings out, otherwise every TU that includes
// mpi.h references libmpi_cxx symbols that jwm_comm (linked to MPI::MPI_C) does not provide.
#ifndef OMPI_SKIP_MPICXX
#define OMPI_SKIP_MPICXX 1
#endif
#ifndef MPICH_SKIP_MPICXX
#define MPICH_SKIP_MPICXX 1
#endif
#include <mpi.h>

#include <cstdint>
#include <string>
#include <vector>

#include "base/check.h"

#define MPI_CHECK(call)                                                          \
  do {                                                                           \
    int mpi_rc_ = (call);                                                        \
    if (mpi_rc_ != MPI_SUCCESS) {                                                \
      char mpi_msg_[MPI_MAX_ERROR_STRING];                                       \
      int mpi_len_ = 0;                                                          \
      MPI_Error_string(mpi_rc_, mpi_msg_, &mpi_len_);                            \
      JWM_FAIL("MPI call {} failed: {}", #call, std::string(mpi_msg_, mpi_len_)); \
    }                                                                            \
  } while (0)

namespace jwm {

// Initializes MPI for the lifetime of the object (MPI_THREAD_FUNNELED: only the main thread calls MPI;
// the loader's prefetch thread never does). Finalizes on destruction.
class MpiSession {
 public:
  MpiSession(int* argc, char*** argv);
  ~MpiSession();
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;
};

class Comm {
 public:
  explicit Comm(MPI_Comm c = MPI_COMM_WORLD);
  int rank() const { return rank_; }
  int size() const { return size_; }
  bool is_root() const { return rank_ == 0; }
  MPI_Comm raw() const { return comm_; }

  void barrier() const;
  // In-place elementwise sum over ranks. n may exceed INT_MAX (split into chunks).
  void allreduce_sum(float* buf, std::size_t n) const;
  void allreduce_sum(double* buf, std::size_t n) const;
  void allreduce_sum(int64_t* buf, std::size_t n) const;
  double allreduce_sum(double v) const;
  int64_t allreduce_max(int64_t v) const;
  int64_t allreduce_min(int64_t v) const;
  void bcast(void* buf, std::size_t bytes, int root = 0) const;
  void bcast(std::string& s, int root = 0) const;
  // Gathers a variable-length byte blob from every rank to every rank (rank order).
  std::vector<std::string> allgather(const std::string& mine) const;

 private:
  MPI_Comm comm_;
  int rank_ = 0;
  int size_ = 1;
};

}  // namespace jwm
