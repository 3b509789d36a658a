// comm.cpp — MPI collectives behind Comm. Counts above INT_MAX are sent in chunks because MPI counts are int.
#include "comm/comm.h"

#include <algorithm>
#include <climits>

namespace jwm {

MpiSession::MpiSession(int* argc, char*** argv) {
  int inited = 0;
  MPI_CHECK(MPI_Initialized(&inited));
  if (!inited) {
    int provided = 0;
    MPI_CHECK(MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided));
  }
  // Errors come back as codes so MPI_CHECK can report file:line instead of MPI aborting silently.
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
}

MpiSession::~MpiSession() {
  int finalized = 0;
  MPI_Finalized(&finalized);
  if (!finalized) MPI_Finalize();
}

Comm::Comm(MPI_Comm c) : comm_(c) {
  MPI_CHECK(MPI_Comm_rank(comm_, &rank_));
  MPI_CHECK(MPI_Comm_size(comm_, &size_));
}

void Comm::barrier() const { MPI_CHECK(MPI_Barrier(comm_)); }

template <class T>
static void allreduce_chunks(MPI_Comm c, T* buf, std::size_t n, MPI_Datatype type, MPI_Op op) {
  const std::size_t chunk = std::size_t(INT_MAX) / 2;
  for (std::size_t off = 0; off < n; off += chunk) {
    int cnt = int(std::min(chunk, n - off));
    MPI_CHECK(MPI_Allreduce(MPI_IN_PLACE, buf + off, cnt, type, op, c));
  }
}

void Comm::allreduce_sum(float* buf, std::size_t n) const {
  if (size_ > 1) allreduce_chunks(comm_, buf, n, MPI_FLOAT, MPI_SUM);
}
void Comm::allreduce_sum(double* buf, std::size_t n) const {
  if (size_ > 1) allreduce_chunks(comm_, buf, n, MPI_DOUBLE, MPI_SUM);
}
void Comm::allreduce_sum(int64_t* buf, std::size_t n) const {
  if (size_ > 1) allreduce_chunks(comm_, buf, n, MPI_INT64_T, MPI_SUM);
}
double Comm::allreduce_sum(double v) const {
  allreduce_sum(&v, 1);
  return v;
}
int64_t Comm::allreduce_max(int64_t v) const {
  if (size_ > 1) MPI_CHECK(MPI_Allreduce(MPI_IN_PLACE, &v, 1, MPI_INT64_T, MPI_MAX, comm_));
  return v;
}
int64_t Comm::allreduce_min(int64_t v) const {
  if (size_ > 1) MPI_CHECK(MPI_Allreduce(MPI_IN_PLACE, &v, 1, MPI_INT64_T, MPI_MIN, comm_));
  return v;
}

void Comm::bcast(void* buf, std::size_t bytes, int root) const {
  if (size_ == 1) return;
  const std::size_t chunk = std::size_t(INT_MAX) / 2;
  char* p = static_cast<char*>(buf);
  for (std::size_t off = 0; off < bytes; off += chunk) {
    int cnt = int(std::min(chunk, bytes - off));
    MPI_CHECK(MPI_Bcast(p + off, cnt, MPI_BYTE, root, comm_));
  }
}

void Comm::bcast(std::string& s, int root) const {
  if (size_ == 1) return;
  int64_t n = int64_t(s.size());
  bcast(&n, sizeof n, root);
  s.resize(std::size_t(n));
  bcast(s.data(), s.size(), root);
}

std::vector<std::string> Comm::allgather(const std::string& mine) const {
  if (size_ == 1) return {mine};
  int len = int(mine.size());
  std::vector<int> lens(size_), displs(size_);
  MPI_CHECK(MPI_Allgather(&len, 1, MPI_INT, lens.data(), 1, MPI_INT, comm_));
  int total = 0;
  for (int r = 0; r < size_; ++r) {
    displs[r] = total;
    total += lens[r];
  }
  std::string all(std::size_t(total), '\0');
  MPI_CHECK(MPI_Allgatherv(mine.data(), len, MPI_BYTE, all.data(), lens.data(), displs.data(), MPI_BYTE, comm_));
  std::vector<std::string> out(size_);
  for (int r = 0; r < size_; ++r) out[r] = all.substr(std::size_t(displs[r]), std::size_t(lens[r]));
  return out;
}

}  // namespace jwm
