// grad_reduce.cpp — chunked MPI_Iallreduce over finalized gradient segments (Note [MPI progress]).
#include "comm/grad_reduce.h"

#include <algorithm>
#include <chrono>

namespace jwm {

static double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

GradAllreduce::GradAllreduce(const Comm& comm, float* grads, int64_t n, int64_t chunk_floats)
    : comm_(comm), g_(grads), n_(n), chunk_(chunk_floats) {
  JWM_CHECK(n >= 0 && chunk_floats > 0 && chunk_floats <= (int64_t(1) << 30),
            "gradient all-reduce: n={} chunk={}: expected n >= 0 and 0 < chunk <= 2^30", n, chunk_floats);
}

GradAllreduce::~GradAllreduce() {
  // an exception between ready() and finish() must not leave MPI writing into freed memory
  for (auto& r : reqs_)
    if (r != MPI_REQUEST_NULL) MPI_Wait(&r, MPI_STATUS_IGNORE);
}

void GradAllreduce::ready(int64_t begin, int64_t end) {
  JWM_CHECK(0 <= begin && begin <= end && end <= n_, "gradient all-reduce: segment [{}, {}) outside [0, {})", begin,
            end, n_);
  segs_.emplace_back(begin, end);
  st_.floats += end - begin;
  if (comm_.size() == 1) return;
  const double t0 = now_s();
  for (int64_t o = begin; o < end; o += chunk_) {
    const int cnt = int(std::min(chunk_, end - o));
    reqs_.push_back(MPI_REQUEST_NULL);
    MPI_CHECK(MPI_Iallreduce(MPI_IN_PLACE, g_ + o, cnt, MPI_FLOAT, MPI_SUM, comm_.raw(), &reqs_.back()));
    ++st_.chunks;
  }
  st_.progress_seconds += now_s() - t0;
  progress();
}

void GradAllreduce::progress() {
  if (reqs_.empty() || done_ == int64_t(reqs_.size())) return;
  const double t0 = now_s();
  done_idx_.resize(reqs_.size());
  int outcount = 0;
  MPI_CHECK(MPI_Testsome(int(reqs_.size()), reqs_.data(), &outcount, done_idx_.data(), MPI_STATUSES_IGNORE));
  if (outcount != MPI_UNDEFINED) done_ += outcount;
  st_.progress_seconds += now_s() - t0;
}

GradReduceStats GradAllreduce::finish() {
  std::sort(segs_.begin(), segs_.end());
  int64_t at = 0;
  for (const auto& [b, e] : segs_) {
    JWM_CHECK(b == at, "gradient all-reduce: segments do not tile the arena (gap or overlap at {}; next segment "
              "[{}, {}))", at, b, e);
    at = e;
  }
  JWM_CHECK(at == n_, "gradient all-reduce: segments end at {}, arena has {} floats", at, n_);
  GradReduceStats s = st_;
  if (comm_.size() > 1) {
    s.chunks_done_before_finish = reqs_.empty() ? 1.0 : double(done_) / double(reqs_.size());
    const double t0 = now_s();
    MPI_CHECK(MPI_Waitall(int(reqs_.size()), reqs_.data(), MPI_STATUSES_IGNORE));
    s.wait_seconds = now_s() - t0;
    const float inv = 1.0f / float(comm_.size());
#pragma omp parallel for simd schedule(static)
    for (int64_t i = 0; i < n_; ++i) g_[i] *= inv;
  } else {
    s.chunks_done_before_finish = 1.0;
  }
  reqs_.clear();
  segs_.clear();
  done_ = 0;
  st_ = GradReduceStats{};
  return s;
}

}  // namespace jwm
