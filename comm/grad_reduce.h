// grad_reduce.h — the gradient all-reduce (average over ranks) overlapped with the backward pass.
// defines: ReduceProgress, reduce_progress_parse, GradReduceStats, GradAllreduce
//
// The gradient arena is block-major (Note [Flat arenas]) and the backward finalizes it back to front in
// contiguous segments (head, then predictor_blocks.{depth−1..0}, then the input embeddings). As soon as a
// segment is final the trainer calls ready(begin, end): the segment is cut into chunks of at most
// `chunk_floats` and one MPI_Iallreduce (in place, MPI_SUM) is started per chunk.
//
// Note [MPI progress]: Open MPI advances a non-blocking collective only inside MPI calls made by the process
// (no asynchronous progress thread in the default build). Two ways to make those calls:
//   * ReduceProgress::calls (default): the calling thread starts the chunks in ready() and progress() —
//     MPI_Testsome over the outstanding chunks — is called after every GEMM of the backward (the trainer sets
//     MatmulCtx::after_call; ready() calls it too); finish() waits for the rest. Progress only between blocks
//     (8 calls per backward at depth 6) left two thirds of the chunks to finish() even on 2 ranks: a 1 MiB
//     chunk's shared-memory transfer takes several progress calls. A ring over p nodes needs 2(p−1) rounds
//     per chunk, so on many nodes the ~64 calls of a backward fall short (docs/performance.md, scaling model).
//   * ReduceProgress::thread: a progress thread of this object owns every MPI call of the reduction from the
//     first ready() of a step to the end of finish(): it starts the chunks ready() queues and polls
//     MPI_Testsome every ~20 µs, independent of the backward's call pattern. The calling thread makes no MPI
//     call in that interval, so MPI_THREAD_SERIALIZED suffices (MpiSession asks for it; checked). The thread
//     sleeps between polls, but it needs a core: worth it where a node keeps one free for it.
// Chunking keeps each collective small enough to complete within a few progress calls instead of stalling on
// one large rendezvous transfer. `jwm bench train` measures how much of the reduction either mode hides.
//
// finish() requires that the ready() segments of this step tile [0, n) exactly (checked), then scales by
// 1/size once (comm.h: the collectives only sum): the result is the mean of the ranks' gradients. Both modes
// start the same chunks in the same order, so they give bit-identical results.
#pragma once
#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <exception>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "comm/comm.h"

namespace jwm {

enum class ReduceProgress { calls, thread };
// "calls" | "thread" (training.reduce_progress); anything else is an error naming `where` and the value.
ReduceProgress reduce_progress_parse(const std::string& s, const std::string& where);
const char* reduce_progress_name(ReduceProgress p);

struct GradReduceStats {
  double wait_seconds = 0;       // inside finish() waiting for outstanding chunks
  double progress_seconds = 0;   // inside MPI calls starting/testing chunks (calls: on the caller's thread,
                                 // within the backward; thread: on the progress thread)
  double chunks_done_before_finish = 0;  // fraction of chunks complete when finish() was entered
  int64_t chunks = 0, floats = 0;
};

class GradAllreduce {
 public:
  // grads (n): the arena the segments index; it must stay valid until finish().
  GradAllreduce(const Comm& comm, float* grads, int64_t n, int64_t chunk_floats = int64_t(1) << 18,
                ReduceProgress mode = ReduceProgress::calls);
  ~GradAllreduce();
  GradAllreduce(const GradAllreduce&) = delete;
  GradAllreduce& operator=(const GradAllreduce&) = delete;

  void ready(int64_t begin, int64_t end);  // [begin, end) of grads is final for this step
  void progress();                         // drive MPI (Note [MPI progress]); a no-op in thread mode
  // Completes every chunk, checks the tiling, averages; returns this step's stats and resets for the next.
  GradReduceStats finish();
  int64_t size() const { return n_; }
  // Chunks of this step complete so far (0 on one rank, where nothing is reduced); for tests and diagnostics.
  int64_t chunks_done() const { return done_.load(std::memory_order_relaxed); }
  ReduceProgress mode() const { return mode_; }

 private:
  void start_chunks(int64_t begin, int64_t end);  // MPI_Iallreduce per chunk (the MPI-owning thread)
  void test_some();                               // MPI_Testsome (the MPI-owning thread)
  void thread_main();
  void thread_drain();                            // thread mode: hand over and wait until every chunk is done

  const Comm& comm_;
  float* g_;
  int64_t n_, chunk_;
  ReduceProgress mode_;
  struct Requests;  // the chunks' MPI requests (grad_reduce.cpp)
  std::unique_ptr<Requests> reqs_;
  std::vector<int> done_idx_;
  std::atomic<int64_t> done_{0};  // chunks complete (written by the MPI-owning thread)
  std::vector<std::pair<int64_t, int64_t>> segs_;
  GradReduceStats st_;
  // thread mode (guarded by mu_): segments queued by ready(), finish() asking for the rest, the thread's reply
  std::thread th_;
  std::mutex mu_;
  std::condition_variable cv_;
  std::vector<std::pair<int64_t, int64_t>> queued_;
  bool draining_ = false, drained_ = false, stop_ = false;
  double thread_progress_s_ = 0;
  std::exception_ptr thread_error_;
};

}  // namespace jwm
