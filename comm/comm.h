// comm.h — the one handle through which jwm talks MPI, and the one home of its protocol: typed collectives,
// typed point-to-point messages and cross-rank error agreement. Passed explicitly as Comm&; no global MPI state.
// defines: jwm::MpiSession, jwm::Comm, jwm::Comm::Request, jwm::SharedCounter, error_capture, comm_run_agreed,
//          comm_wait_idle, comm_recv_idle, comm_agree_file, comm_agree_options
//
// No MPI type is visible here (only comm/'s own sources include <mpi.h>, through comm/mpi_detail.h): callers
// outside comm/ cannot make an MPI call, so every protocol of jwm is written in comm/.
// A Comm wraps an MPI communicator (MPI_COMM_WORLD by default, Comm::self() for this process alone). Everything
// is blocking unless named i… (isend/iprobe). Counts above INT_MAX (MPI counts are int) are moved in chunks of at most max_chunk()
// elements; sums never scale (averaging is the caller's division by size()).
//
// Note [Error agreement]: a rank that fails inside a phase must not leave the others waiting in the next
// collective. Run the phase under error_capture (or comm_run_agreed), then call error_agree: if any rank
// failed, every rank throws jwm::Error — the failing rank its own message, the others "rank r: <message>"
// of the lowest failing rank r — so every process exits with the same one-line cause.
#pragma once
#include <cstddef>
#include <cstdint>
#include <exception>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "base/check.h"

namespace jwm {

// This process's rank in MPI_COMM_WORLD, or -1 before MPI_Init / after MPI_Finalize (for error messages).
int mpi_world_rank();

// Initializes MPI for the lifetime of the object (MPI_THREAD_SERIALIZED: one thread at a time calls MPI —
// the main thread, or the gradient all-reduce's progress thread while the main thread waits for it
// (comm/grad_reduce.h); the loader's prefetch thread never does). Finalizes on destruction.
class MpiSession {
 public:
  MpiSession(int* argc, char*** argv);
  ~MpiSession();
  MpiSession(const MpiSession&) = delete;
  MpiSession& operator=(const MpiSession&) = delete;
};

class Comm {
 public:
  struct Handle;  // the MPI communicator (defined in comm/mpi_detail.h); shared by copies of a Comm
  Comm();         // MPI_COMM_WORLD
  static Comm self();  // this process alone (MPI_COMM_SELF): a private cache, a one-process reference run
  int rank() const { return rank_; }
  int size() const { return size_; }
  // Ranks of this communicator on this rank's node (shared-memory domain; MPI_COMM_TYPE_SHARED). Collective.
  int node_size() const;
  bool is_root() const { return rank_ == 0; }
  // For comm/'s own sources (comm/mpi_detail.h completes the type); useless anywhere else.
  const Handle& handle() const { return *h_; }

  // Ranks with the same color form a new communicator, ordered by key (MPI_Comm_split); freed with its
  // last copy.
  Comm split(int color, int key) const;

  // ---- collectives (every rank calls them in the same order) ----
  void barrier() const;
  // In-place elementwise sum over ranks. n may exceed INT_MAX (chunked).
  void allreduce_sum(float* buf, std::size_t n) const;
  void allreduce_sum(double* buf, std::size_t n) const;
  void allreduce_sum(int64_t* buf, std::size_t n) const;
  double allreduce_sum(double v) const;
  int64_t allreduce_max(int64_t v) const;
  int64_t allreduce_min(int64_t v) const;
  void bcast(void* buf, std::size_t bytes, int root = 0) const;
  void bcast(std::string& s, int root = 0) const;
  // Gathers a variable-length byte blob from every rank to every rank (rank order); any total size.
  std::vector<std::string> allgather(const std::string& mine) const;
  // Note [Error agreement]: my_error is "" if this rank succeeded. Returns normally only if every rank did.
  void error_agree(const std::string& my_error) const;

  // ---- point-to-point (byte messages of at most max_chunk() bytes; tags chosen by the protocol) ----
  class Request {
   public:
    struct Handle;  // the MPI request (comm/mpi_detail.h)
    Request();
    Request(Request&& o) noexcept;
    Request& operator=(Request&& o) noexcept;  // a still-pending request assigned over is waited for first
    ~Request();  // a still-pending request is waited for: a buffer is never freed under a send
    bool done() const;

   private:
    friend class Comm;
    std::unique_ptr<Handle> h_;
  };
  // A collective, here because it returns a Request. Starts a barrier (MPI_Ibarrier): a rank with nothing to do can wait for the others without spinning
  // (test() + sleep) where a blocking collective would busy-poll a core another rank needs.
  Request ibarrier() const;
  void send(const void* buf, std::size_t bytes, int dest, int tag) const;
  // Starts sending; buf must stay alive and unchanged until the request is done.
  Request isend(const void* buf, std::size_t bytes, int dest, int tag) const;
  bool test(Request& r) const;  // true once the operation completed (the request is then done())
  void wait(Request& r) const;
  // Size in bytes of the next message from src with tag, if one has arrived (does not receive it).
  std::optional<std::size_t> iprobe(int src, int tag) const;
  // Receives exactly `bytes` bytes from src with tag; fails naming both sizes if the message differs.
  void recv(void* buf, std::size_t bytes, int src, int tag) const;
  // Receives the next message from src with tag, whatever its size (blocking).
  std::string recv(int src, int tag) const;

  // Largest element count one MPI call moves (INT_MAX / 2 by default). Tests lower it to exercise chunking.
  std::size_t max_chunk() const { return max_chunk_; }
  void set_max_chunk(std::size_t n);

 private:
  explicit Comm(std::shared_ptr<const Handle> h);
  std::shared_ptr<const Handle> h_;  // a communicator created by split() is freed with its last copy
  int rank_ = 0;
  int size_ = 1;
  std::size_t max_chunk_;
};

// A 64-bit counter on rank 0 of a group that every rank advances atomically (one-sided fetch-and-add, MPI-3
// RMA), without rank 0's participation: ranks take work items (episodes) in the order they ask for them.
// Construction (value 0) and destruction are collective: every rank of the group constructs it and every rank
// destroys it, failed or not, so keep what may throw between the two under error_capture.
class SharedCounter {
 public:
  explicit SharedCounter(const Comm& comm);
  ~SharedCounter();
  SharedCounter(const SharedCounter&) = delete;
  SharedCounter& operator=(const SharedCounter&) = delete;
  // Adds n and returns the value before (the values handed out over all ranks are each handed out once).
  int64_t fetch_add(int64_t n) const;

 private:
  struct Window;  // comm/mpi_detail.h
  Comm comm_;
  std::unique_ptr<Window> win_;
};

// Runs f and returns "" or the message of what it threw, so a failing rank still reaches error_agree.
template <class F>
std::string error_capture(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    const std::string m = e.what();
    return m.empty() ? "unknown error" : m;
  } catch (...) {
    return "unknown non-standard exception";
  }
  return "";
}

// Runs f on every rank, then error_agree: one call for a phase any rank may fail in.
template <class F>
void comm_run_agreed(const Comm& comm, F&& f) {
  comm.error_agree(error_capture(static_cast<F&&>(f)));
}

// Waits for r by test() and a short sleep between tests (poll_ms), never spinning: for a rank that idles while
// others compute on the same cores (evaluation ranks between epochs, training ranks after the last step).
void comm_wait_idle(const Comm& comm, Comm::Request& r, int poll_ms = 20);
// Receives the next message from src with tag the same way: iprobe() and a sleep until it has arrived.
std::string comm_recv_idle(const Comm& comm, int src, int tag, int poll_ms = 20);
// Every rank must read the same file: with node-local disks one path can name different files on different
// nodes, and a run that mixes them returns garbage with exit 0. Each rank digests size + first and last
// 64 KiB of `path` (cheap for any size; HDF5 and safetensors keep their headers at the start) and compares
// with rank 0; a mismatch fails on every rank: "<what> <path>: rank r reads a different file than rank 0".
// Collective. A missing/unreadable file fails too (on every rank, naming it).
void comm_agree_file(const Comm& comm, const std::string& what, const std::string& path);
// Note [Launch agreement]: an MPMD launch (`mpirun -np 1 jwm X A : -np 1 jwm X B`) or a wrapper that edits one
// task's arguments gives ranks different options; ranks that disagree on the shape of the job split their work
// differently and then wait for each other forever, or write one directory with two configurations. So every
// rank compares the options that shape the job ({name, value} in a fixed order) with rank 0's before it acts on
// any of them, and a difference ends every rank with one line naming the option:
// "<cmd>: rank r was launched with <name> = <value>, rank 0 with <value>: ...". Collective.
void comm_agree_options(const Comm& comm, const std::string& cmd,
                        const std::vector<std::pair<std::string, std::string>>& mine);

}  // namespace jwm
