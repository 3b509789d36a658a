// grad_reduce.cpp — chunked MPI_Iallreduce over finalized gradient segments (Note [MPI progress]).
#include "comm/grad_reduce.h"

#include <algorithm>
#include <chrono>

#include "base/clock.h"
#include "comm/mpi_detail.h"

namespace jwm {

struct GradAllreduce::Requests : std::vector<MPI_Request> {};



GradAllreduce::GradAllreduce(const Comm& comm, float* grads, int64_t n, int64_t chunk_floats, ReduceProgress mode)
    : comm_(comm), g_(grads), n_(n), chunk_(chunk_floats), mode_(mode), reqs_(std::make_unique<Requests>()) {
  JWM_CHECK(n >= 0 && chunk_floats > 0 && chunk_floats <= (int64_t(1) << 30),
            "gradient all-reduce: n={} chunk={}: expected n >= 0 and 0 < chunk <= 2^30", n, chunk_floats);
  if (mode_ == ReduceProgress::thread && comm_.size() > 1) {
    int level = 0;
    MPI_CHECK(MPI_Query_thread(&level));
    JWM_CHECK(level >= MPI_THREAD_SERIALIZED,
              "training.reduce_progress thread: MPI provides thread level {}, expected MPI_THREAD_SERIALIZED ({}) or "
              "higher (use reduce_progress: calls)", level, int(MPI_THREAD_SERIALIZED));
    th_ = std::thread([this] { thread_main(); });
  }
}

GradAllreduce::~GradAllreduce() {
  // an exception between ready() and finish() must not leave MPI writing into freed memory
  if (th_.joinable()) {
    try {
      thread_drain();
    } catch (...) {  // already failing: the first error is the one reported
    }
    {
      std::lock_guard<std::mutex> lk(mu_);
      stop_ = true;
    }
    cv_.notify_all();
    th_.join();
  }
  for (auto& r : *reqs_)
    if (r != MPI_REQUEST_NULL) MPI_Wait(&r, MPI_STATUS_IGNORE);
}

void GradAllreduce::ready(int64_t begin, int64_t end) {
  JWM_CHECK(0 <= begin && begin <= end && end <= n_, "gradient all-reduce: segment [{}, {}) outside [0, {})", begin,
            end, n_);
  segs_.emplace_back(begin, end);
  st_.floats += end - begin;
  st_.chunks += (end - begin + chunk_ - 1) / chunk_;
  if (comm_.size() == 1) return;
  if (mode_ == ReduceProgress::thread) {
    {
      std::lock_guard<std::mutex> lk(mu_);
      queued_.emplace_back(begin, end);
    }
    cv_.notify_all();
    return;
  }
  const double t0 = now_s();
  start_chunks(begin, end);
  st_.progress_seconds += now_s() - t0;
  progress();
}

void GradAllreduce::start_chunks(int64_t begin, int64_t end) {
  for (int64_t o = begin; o < end; o += chunk_) {
    const int cnt = int(std::min(chunk_, end - o));
    reqs_->push_back(MPI_REQUEST_NULL);
    MPI_CHECK(MPI_Iallreduce(MPI_IN_PLACE, g_ + o, cnt, MPI_FLOAT, MPI_SUM, comm_.handle().c, &reqs_->back()));
  }
}

void GradAllreduce::test_some() {
  if (reqs_->empty() || done_.load(std::memory_order_relaxed) == int64_t(reqs_->size())) return;
  done_idx_.resize(reqs_->size());
  int outcount = 0;
  MPI_CHECK(MPI_Testsome(int(reqs_->size()), reqs_->data(), &outcount, done_idx_.data(), MPI_STATUSES_IGNORE));
  if (outcount != MPI_UNDEFINED) done_.fetch_add(outcount, std::memory_order_relaxed);
}

void GradAllreduce::progress() {
  if (mode_ == ReduceProgress::thread || reqs_->empty() || done_.load(std::memory_order_relaxed) == int64_t(reqs_->size()))
    return;  // nothing outstanding: no MPI call, no timing (called after every GEMM)
  const double t0 = now_s();
  test_some();
  st_.progress_seconds += now_s() - t0;
}

// The progress thread: idle until a step queues its first segment, then the only thread calling MPI until
// finish() has everything drained (Note [MPI progress]).
void GradAllreduce::thread_main() {
  std::unique_lock<std::mutex> lk(mu_);
  for (;;) {
    cv_.wait(lk, [&] { return stop_ || draining_ || !queued_.empty(); });
    if (stop_) return;
    try {
      for (;;) {
        std::vector<std::pair<int64_t, int64_t>> segs;
        segs.swap(queued_);
        const bool drain = draining_;  // set by finish() after the step's last ready(): nothing more will come
        lk.unlock();
        const double t0 = now_s();
        for (const auto& [b, e] : segs) start_chunks(b, e);
        if (drain) {
          thread_progress_s_ += now_s() - t0;
          MPI_CHECK(MPI_Waitall(int(reqs_->size()), reqs_->data(), MPI_STATUSES_IGNORE));
          done_.store(int64_t(reqs_->size()), std::memory_order_relaxed);
          lk.lock();
          break;
        }
        test_some();
        thread_progress_s_ += now_s() - t0;
        std::this_thread::sleep_for(std::chrono::microseconds(20));
        lk.lock();
      }
    } catch (...) {
      thread_error_ = std::current_exception();
      if (!lk.owns_lock()) lk.lock();
    }
    drained_ = true;
    cv_.notify_all();
    cv_.wait(lk, [&] { return stop_ || !drained_; });  // finish() takes the result before the next step starts
    if (stop_) return;
  }
}

void GradAllreduce::thread_drain() {
  std::unique_lock<std::mutex> lk(mu_);
  draining_ = true;
  cv_.notify_all();
  cv_.wait(lk, [&] { return drained_; });
  draining_ = drained_ = false;
  cv_.notify_all();
  if (thread_error_) {
    std::exception_ptr e = thread_error_;
    thread_error_ = nullptr;
    std::rethrow_exception(e);
  }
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
    s.chunks_done_before_finish = s.chunks == 0 ? 1.0 : double(done_.load()) / double(s.chunks);
    const double t0 = now_s();
    if (mode_ == ReduceProgress::thread) {
      thread_drain();
      s.progress_seconds = thread_progress_s_;  // read after the hand-back (ordered by mu_)
      thread_progress_s_ = 0;
    } else {
      MPI_CHECK(MPI_Waitall(int(reqs_->size()), reqs_->data(), MPI_STATUSES_IGNORE));
    }
    s.wait_seconds = now_s() - t0;
    const float inv = 1.0f / float(comm_.size());
#pragma omp parallel for simd schedule(static)
    for (int64_t i = 0; i < n_; ++i) g_[i] *= inv;
  } else {
    s.chunks_done_before_finish = 1.0;
  }
  reqs_->clear();
  segs_.clear();
  done_ = 0;
  st_ = GradReduceStats{};
  return s;
}

}  // namespace jwm
