// grad_reduce.h — the gradient all-reduce (average over ranks) overlapped with the backward pass.
// defines: GradReduceStats, GradAllreduce
//
// The gradient arena is block-major (Note [Flat arenas]) and the backward finalizes it back to front in
// contiguous segments (head, then predictor_blocks.{depth−1..0}, then the input embeddings). As soon as a
// segment is final the trainer calls ready(begin, end): the segment is cut into chunks of at most
// `chunk_floats` and one MPI_Iallreduce (in place, MPI_SUM) is started per chunk.
//
// Note [MPI progress]: Open MPI advances a non-blocking collective only inside MPI calls made by the process
// (no asynchronous progress thread in the default build, and comm.h initializes MPI_THREAD_FUNNELED so no
// other thread may call MPI). progress() — MPI_Testsome over the outstanding chunks — is therefore called
// after every GEMM of the backward (the trainer sets MatmulCtx::after_call; ready() calls it too), and
// finish() waits for the rest. Progress only between blocks (8 calls per backward at depth 6) left two thirds
// of the chunks to finish() even on 2 ranks: a 1 MiB chunk's shared-memory transfer takes several progress
// calls. Chunking keeps each collective small enough to complete within a few progress calls instead of
// stalling on one large rendezvous transfer. `jwm bench train` measures how much of the reduction this hides.
//
// finish() requires that the ready() segments of this step tile [0, n) exactly (checked), then scales by
// 1/size once (Note [Gradient average] in comm.h): the result is the mean of the ranks' gradients.
#pragma once
#include <cstdint>
#include <vector>

#include "comm/comm.h"

namespace jwm {

struct GradReduceStats {
  double wait_seconds = 0;       // inside finish() waiting for outstanding chunks
  double progress_seconds = 0;   // inside ready()/progress() (starting chunks, MPI_Testsome)
  double chunks_done_before_finish = 0;  // fraction of chunks complete when finish() was entered
  int64_t chunks = 0, floats = 0;
};

class GradAllreduce {
 public:
  // grads (n): the arena the segments index; it must stay valid until finish().
  GradAllreduce(const Comm& comm, float* grads, int64_t n, int64_t chunk_floats = int64_t(1) << 18);
  ~GradAllreduce();
  GradAllreduce(const GradAllreduce&) = delete;
  GradAllreduce& operator=(const GradAllreduce&) = delete;

  void ready(int64_t begin, int64_t end);  // [begin, end) of grads is final for this step
  void progress();                         // drive MPI (Note [MPI progress])
  // Completes every chunk, checks the tiling, averages; returns this step's stats and resets for the next.
  GradReduceStats finish();
  int64_t size() const { return n_; }

 private:
  const Comm& comm_;
  float* g_;
  int64_t n_, chunk_;
  std::vector<MPI_Request> reqs_;
  std::vector<int> done_idx_;
  int64_t done_ = 0;
  std::vector<std::pair<int64_t, int64_t>> segs_;
  GradReduceStats st_;
};

}  // namespace jwm
