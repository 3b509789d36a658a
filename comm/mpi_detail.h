// mpi_detail.h — what only comm/'s own sources (and tests/comm/) see: <mpi.h>, MPI_CHECK and the MPI objects
// behind Comm, Comm::Request and SharedCounter. Nothing outside comm/ includes it (scripts/check-layering.sh;
// the compiler too: MPI's include directory is PRIVATE to jwm_comm).
// defines: Comm::Handle, Comm::Request::Handle, SharedCounter::Window, mpi_fail, MPI_CHECK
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

#include "comm/comm.h"

namespace jwm {

[[noreturn]] void mpi_fail(const char* file, int line, const char* call, int rc);

struct Comm::Handle {
  MPI_Comm c = MPI_COMM_NULL;
  bool owned = false;  // created by split(): freed here (unless MPI is already finalized)
  Handle(MPI_Comm comm, bool own) : c(comm), owned(own) {}
  ~Handle();
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
};

struct Comm::Request::Handle {
  MPI_Request r = MPI_REQUEST_NULL;
  ~Handle();  // waits for a pending request
};

struct SharedCounter::Window {
  MPI_Win win = MPI_WIN_NULL;
  int64_t* value = nullptr;  // rank 0's counter (null elsewhere)
};

}  // namespace jwm

// Throws jwm::Error "file:line: rank R: MPI call <call> failed: <MPI's error string>".
#define MPI_CHECK(call)                                                     \
  do {                                                                      \
    const int mpi_rc_ = (call);                                             \
    if (mpi_rc_ != MPI_SUCCESS) [[unlikely]] ::jwm::mpi_fail(__FILE__, __LINE__, #call, mpi_rc_); \
  } while (0)
