// comm.cpp — MPI behind Comm. Counts above max_chunk() go in chunks because MPI counts are int.
#include "comm/comm.h"

#include <fmt/format.h>

#include <algorithm>
#include <cerrno>
#include <climits>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <exception>
#include <thread>

#include "base/file_identity.h"
#include "base/sha256.h"
#include "comm/mpi_detail.h"

namespace jwm {

int mpi_world_rank() {
  int inited = 0, finalized = 0;
  MPI_Initialized(&inited);
  MPI_Finalized(&finalized);
  if (!inited || finalized) return -1;
  int r = -1;
  MPI_Comm_rank(MPI_COMM_WORLD, &r);
  return r;
}

void mpi_fail(const char* file, int line, const char* call, int rc) {
  char msg[MPI_MAX_ERROR_STRING];
  int len = 0;
  if (MPI_Error_string(rc, msg, &len) != MPI_SUCCESS) len = std::snprintf(msg, sizeof msg, "error code %d", rc);
  fail_at(file, line, fmt::format("rank {}: MPI call {} failed: {}", mpi_world_rank(), call, std::string(msg, len)));
}

MpiSession::MpiSession(int* argc, char*** argv) {
  int inited = 0;
  MPI_CHECK(MPI_Initialized(&inited));
  if (!inited) {
    int provided = 0;
    MPI_CHECK(MPI_Init_thread(argc, argv, MPI_THREAD_SERIALIZED, &provided));
  }
  // Errors come back as codes so MPI_CHECK can report file:line instead of MPI aborting silently.
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
}

MpiSession::~MpiSession() {
  // Unwinding an error: leave MPI up. `jwm` prints the error, settles an agreed one with the other ranks
  // (AgreedError::settle needs MPI) and ends the process without finalizing.
  if (std::uncaught_exceptions() > 0) return;
  int finalized = 0;
  MPI_Finalized(&finalized);
  if (!finalized) MPI_Finalize();
}

Comm::Handle::~Handle() {
  int finalized = 0;
  MPI_Finalized(&finalized);
  if (owned && !finalized) MPI_Comm_free(&c);
}

Comm::Comm(std::shared_ptr<const Handle> h) : h_(std::move(h)), max_chunk_(std::size_t(INT_MAX) / 2) {
  MPI_CHECK(MPI_Comm_rank(h_->c, &rank_));
  MPI_CHECK(MPI_Comm_size(h_->c, &size_));
}

Comm::Comm() : Comm(std::make_shared<Handle>(MPI_COMM_WORLD, false)) {}

Comm Comm::self() { return Comm(std::make_shared<Handle>(MPI_COMM_SELF, false)); }

int Comm::node_size() const {
  MPI_Comm node;
  MPI_CHECK(MPI_Comm_split_type(h_->c, MPI_COMM_TYPE_SHARED, rank_, MPI_INFO_NULL, &node));
  int n = 1;
  MPI_CHECK(MPI_Comm_size(node, &n));
  MPI_CHECK(MPI_Comm_free(&node));
  return n;
}

Comm Comm::split(int color, int key) const {
  MPI_Comm c;
  MPI_CHECK(MPI_Comm_split(h_->c, color, key, &c));
  auto h = std::make_shared<Handle>(c, true);  // freed with the last copy, also if the next call fails
  MPI_CHECK(MPI_Comm_set_errhandler(c, MPI_ERRORS_RETURN));
  Comm out(std::move(h));
  out.max_chunk_ = max_chunk_;
  return out;
}

void Comm::set_max_chunk(std::size_t n) {
  JWM_CHECK(n >= 1 && n <= std::size_t(INT_MAX), "Comm::set_max_chunk({}): expected 1..INT_MAX", n);
  max_chunk_ = n;
}

void Comm::barrier() const { MPI_CHECK(MPI_Barrier(h_->c)); }

Comm::Request Comm::ibarrier() const {
  Request r;
  r.h_ = std::make_unique<Request::Handle>();
  MPI_CHECK(MPI_Ibarrier(h_->c, &r.h_->r));
  return r;
}

template <class T>
static void allreduce_chunks(MPI_Comm c, std::size_t chunk, T* buf, std::size_t n, MPI_Datatype type, MPI_Op op) {
  for (std::size_t off = 0; off < n; off += chunk) {
    const int cnt = int(std::min(chunk, n - off));
    MPI_CHECK(MPI_Allreduce(MPI_IN_PLACE, buf + off, cnt, type, op, c));
  }
}

void Comm::allreduce_sum(float* buf, std::size_t n) const {
  if (size_ > 1) allreduce_chunks(h_->c, max_chunk_, buf, n, MPI_FLOAT, MPI_SUM);
}
void Comm::allreduce_sum(double* buf, std::size_t n) const {
  if (size_ > 1) allreduce_chunks(h_->c, max_chunk_, buf, n, MPI_DOUBLE, MPI_SUM);
}
void Comm::allreduce_sum(int64_t* buf, std::size_t n) const {
  if (size_ > 1) allreduce_chunks(h_->c, max_chunk_, buf, n, MPI_INT64_T, MPI_SUM);
}
double Comm::allreduce_sum(double v) const {
  allreduce_sum(&v, 1);
  return v;
}
int64_t Comm::allreduce_max(int64_t v) const {
  if (size_ > 1) MPI_CHECK(MPI_Allreduce(MPI_IN_PLACE, &v, 1, MPI_INT64_T, MPI_MAX, h_->c));
  return v;
}
int64_t Comm::allreduce_min(int64_t v) const {
  if (size_ > 1) MPI_CHECK(MPI_Allreduce(MPI_IN_PLACE, &v, 1, MPI_INT64_T, MPI_MIN, h_->c));
  return v;
}

void Comm::bcast(void* buf, std::size_t bytes, int root) const {
  if (size_ == 1) return;
  char* p = static_cast<char*>(buf);
  for (std::size_t off = 0; off < bytes; off += max_chunk_) {
    const int cnt = int(std::min(max_chunk_, bytes - off));
    MPI_CHECK(MPI_Bcast(p + off, cnt, MPI_BYTE, root, h_->c));
  }
}

void Comm::bcast(std::string& s, int root) const {
  if (size_ == 1) return;
  int64_t n = int64_t(s.size());
  bcast(&n, sizeof n, root);
  s.resize(std::size_t(n));
  bcast(s.data(), s.size(), root);
}

// Lengths first, then each rank's blob broadcast from it: no int displacement limits the total.
std::vector<std::string> Comm::allgather(const std::string& mine) const {
  if (size_ == 1) return {mine};
  std::vector<int64_t> lens(std::size_t(size_), 0);
  lens[std::size_t(rank_)] = int64_t(mine.size());
  allreduce_sum(lens.data(), lens.size());
  std::vector<std::string> out(static_cast<std::size_t>(size_));
  for (int r = 0; r < size_; ++r) {
    std::string& b = out[std::size_t(r)];
    if (r == rank_) b = mine;
    else b.resize(std::size_t(lens[std::size_t(r)]));
    bcast(b.data(), b.size(), r);
  }
  return out;
}

void Comm::error_agree(const std::string& my_error) const {
  const std::vector<std::string> all = allgather(my_error);
  for (int r = 0; r < size_; ++r) {
    const std::string& m = all[std::size_t(r)];
    if (m.empty()) continue;
    AgreedError e(r == rank_ ? m : fmt::format("rank {}: {}", r, m));
    // The communicator outlives this Comm (the handle keeps a split one alive, MpiSession keeps MPI up while an
    // exception unwinds), so the top level can still meet the other ranks after printing.
    e.settle = [h = h_] {
      const MPI_Comm c = h->c;
      int fin = 0;
      MPI_Finalized(&fin);
      if (fin) return;
      MPI_Request req;
      if (MPI_Ibarrier(c, &req) != MPI_SUCCESS) return;
      // bounded: a rank that caught the error and went on must not hang the others forever
      const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(10);
      for (int done = 0; !done && std::chrono::steady_clock::now() < until;) {
        if (MPI_Test(&req, &done, MPI_STATUS_IGNORE) != MPI_SUCCESS) return;
        if (!done) std::this_thread::sleep_for(std::chrono::milliseconds(1));
      }
    };
    throw e;
  }
}

// ---- point-to-point ----------------------------------------------------------------------------------

static int message_count(std::size_t bytes, std::size_t max_chunk, const char* what, int peer, int tag) {
  JWM_CHECK(bytes <= max_chunk, "{} of {} bytes to/from rank {} (tag {}): larger than one MPI message ({} bytes)",
            what, bytes, peer, tag, max_chunk);
  return int(bytes);
}

Comm::Request::Handle::~Handle() {
  if (r != MPI_REQUEST_NULL) MPI_Wait(&r, MPI_STATUS_IGNORE);
}

Comm::Request::Request() = default;
Comm::Request::Request(Request&& o) noexcept = default;
Comm::Request& Comm::Request::operator=(Request&& o) noexcept = default;  // the old handle waits as it goes
Comm::Request::~Request() = default;
bool Comm::Request::done() const { return !h_ || h_->r == MPI_REQUEST_NULL; }

void Comm::send(const void* buf, std::size_t bytes, int dest, int tag) const {
  const int n = message_count(bytes, max_chunk_, "send", dest, tag);
  MPI_CHECK(MPI_Send(buf, n, MPI_BYTE, dest, tag, h_->c));
}

Comm::Request Comm::isend(const void* buf, std::size_t bytes, int dest, int tag) const {
  const int n = message_count(bytes, max_chunk_, "isend", dest, tag);
  Request r;
  r.h_ = std::make_unique<Request::Handle>();
  MPI_CHECK(MPI_Isend(buf, n, MPI_BYTE, dest, tag, h_->c, &r.h_->r));
  return r;
}

bool Comm::test(Request& r) const {
  if (r.done()) return true;
  int flag = 0;
  MPI_CHECK(MPI_Test(&r.h_->r, &flag, MPI_STATUS_IGNORE));
  return flag != 0;
}

void Comm::wait(Request& r) const {
  if (!r.done()) MPI_CHECK(MPI_Wait(&r.h_->r, MPI_STATUS_IGNORE));
}

std::optional<std::size_t> Comm::iprobe(int src, int tag) const {
  int ready = 0;
  MPI_Status st;
  MPI_CHECK(MPI_Iprobe(src, tag, h_->c, &ready, &st));
  if (!ready) return std::nullopt;
  int count = 0;
  MPI_CHECK(MPI_Get_count(&st, MPI_BYTE, &count));
  return std::size_t(count);
}

void Comm::recv(void* buf, std::size_t bytes, int src, int tag) const {
  const int n = message_count(bytes, max_chunk_, "recv", src, tag);
  MPI_Status st;
  MPI_CHECK(MPI_Recv(buf, n, MPI_BYTE, src, tag, h_->c, &st));
  int count = 0;
  MPI_CHECK(MPI_Get_count(&st, MPI_BYTE, &count));
  JWM_CHECK(count == n, "recv from rank {} (tag {}): got {} bytes, expected {}", src, tag, count, n);
}

std::string Comm::recv(int src, int tag) const {
  MPI_Status st;
  MPI_CHECK(MPI_Probe(src, tag, h_->c, &st));
  int count = 0;
  MPI_CHECK(MPI_Get_count(&st, MPI_BYTE, &count));
  std::string b(std::size_t(count), '\0');
  MPI_CHECK(MPI_Recv(b.data(), count, MPI_BYTE, src, tag, h_->c, MPI_STATUS_IGNORE));
  return b;
}

// ---- shared counter ------------------------------------------------------------------------------------

SharedCounter::SharedCounter(const Comm& comm) : comm_(comm), win_(std::make_unique<Window>()) {
  const MPI_Aint bytes = comm_.is_root() ? MPI_Aint(sizeof(int64_t)) : 0;
  MPI_CHECK(MPI_Win_allocate(bytes, int(sizeof(int64_t)), MPI_INFO_NULL, comm_.handle().c, &win_->value, &win_->win));
  if (comm_.is_root()) *win_->value = 0;
  comm_.barrier();  // nobody adds before rank 0 has set the value
}

SharedCounter::~SharedCounter() {
  if (win_->win != MPI_WIN_NULL) MPI_Win_free(&win_->win);  // collective: every rank of the group
}

int64_t SharedCounter::fetch_add(int64_t n) const {
  int64_t prev = 0;
  MPI_CHECK(MPI_Win_lock(MPI_LOCK_SHARED, 0, 0, win_->win));
  MPI_CHECK(MPI_Fetch_and_op(&n, &prev, MPI_INT64_T, 0, 0, MPI_SUM, win_->win));
  MPI_CHECK(MPI_Win_unlock(0, win_->win));
  return prev;
}

void comm_wait_idle(const Comm& comm, Comm::Request& r, int poll_ms) {
  while (!comm.test(r)) std::this_thread::sleep_for(std::chrono::milliseconds(poll_ms));
}

std::string comm_recv_idle(const Comm& comm, int src, int tag, int poll_ms) {
  while (!comm.iprobe(src, tag)) std::this_thread::sleep_for(std::chrono::milliseconds(poll_ms));
  return comm.recv(src, tag);
}

void comm_agree_file(const Comm& comm, const std::string& what, const std::string& path) {
  std::string digest;
  comm.error_agree(error_capture([&] {
    std::FILE* f = ::fdopen(file_open_read(what, path), "rb");  // a FIFO is refused, not waited on
    JWM_CHECK(f, "{} {}: cannot open: {}", what, path, std::strerror(errno));
    Sha256 h;
    std::vector<uint8_t> buf(64 << 10);
    std::fseek(f, 0, SEEK_END);
    const int64_t size = std::ftell(f);
    h.update(&size, sizeof size);
    std::fseek(f, 0, SEEK_SET);
    h.update(buf.data(), std::fread(buf.data(), 1, buf.size(), f));
    if (size > int64_t(buf.size()) && std::fseek(f, -static_cast<long>(buf.size()), SEEK_END) == 0)
      h.update(buf.data(), std::fread(buf.data(), 1, buf.size(), f));
    std::fclose(f);
    digest = sha256_hex(h.digest());
  }));
  const std::vector<std::string> all = comm.allgather(digest);
  comm.error_agree(error_capture([&] {
    for (int r = 1; r < comm.size(); ++r)
      JWM_CHECK(all[std::size_t(r)] == all[0],
                "{} {}: rank {} reads a different file than rank 0 at this path (size or content differs; "
                "node-local copies?): expected every rank to see the same file",
                what, path, r);
  }));
}

}  // namespace jwm

namespace jwm {

void comm_agree_options(const Comm& comm, const std::string& cmd,
                        const std::vector<std::pair<std::string, std::string>>& mine) {
  // One string per rank: the values in order, each prefixed by its length (a value may hold any byte).
  const auto pack = [](const std::vector<std::pair<std::string, std::string>>& kv) {
    std::string p;
    for (const auto& e : kv) p += std::to_string(e.second.size()) + ":" + e.second;
    return p;
  };
  const auto unpack = [](const std::string& p) {
    std::vector<std::string> v;
    for (std::size_t i = 0; i < p.size();) {
      const std::size_t c = p.find(':', i);
      const std::size_t n = std::stoull(p.substr(i, c - i));
      v.push_back(p.substr(c + 1, n));
      i = c + 1 + n;
    }
    return v;
  };
  const std::vector<std::string> all = comm.allgather(pack(mine));
  comm.error_agree(error_capture([&] {
    const std::vector<std::string> root = unpack(all[0]);
    for (int r = 1; r < comm.size(); ++r) {
      if (all[std::size_t(r)] == all[0]) continue;
      const std::vector<std::string> other = unpack(all[std::size_t(r)]);
      for (std::size_t k = 0; k < mine.size(); ++k) {
        const std::string v0 = k < root.size() ? root[k] : "nothing", vr = k < other.size() ? other[k] : "nothing";
        JWM_CHECK(v0 == vr,
                  "{}: rank {} was launched with {} = {}, rank 0 with {}: expected every rank of the job to be given "
                  "the same options (an MPMD launch with different arguments?)",
                  cmd, r, mine[k].first, vr, v0);
      }
      JWM_FAIL("{}: rank {} was launched with other options than rank 0 (an MPMD launch with different arguments?)",
               cmd, r);
    }
  }));
}

}  // namespace jwm
