// progress.cpp — ProgressBar (see progress.h).
#include "base/progress.h"

#include <algorithm>
#include <cstdio>

namespace jwm {

ProgressBar::ProgressBar(bool on, std::string label, int64_t total, std::string unit, std::string rate_unit)
    : on_(on), label_(std::move(label)), unit_(std::move(unit)), total_(total) {
  rate_unit_ = rate_unit.empty() ? unit_ + "/s" : std::move(rate_unit);
  t0_ = last_ = clock::now();
}

ProgressBar::~ProgressBar() {
  if (open_line_) std::fputc('\n', stderr);
}

double ProgressBar::seconds() const { return std::chrono::duration<double>(clock::now() - t0_).count(); }

void ProgressBar::set(int64_t done) {
  done_ = done;
  if (!on_) return;
  const auto now = clock::now();
  if (done_ < total_ && now - last_ < std::chrono::milliseconds(200)) return;
  last_ = now;
  const double el = std::chrono::duration<double>(now - t0_).count();
  const double rate = el > 0 ? double(done_) / el : 0;
  const double eta = rate > 0 ? double(total_ - done_) / rate : 0;
  const int width = 30;
  const int fill = total_ > 0 ? static_cast<int>(width * std::clamp<int64_t>(done_, 0, total_) / total_) : width;
  std::fprintf(stderr, "\r%s [%s%s] %lld/%lld %s  %.1f %s  ETA %d:%02d ", label_.c_str(), std::string(fill, '#').c_str(),
               std::string(width - fill, '.').c_str(), static_cast<long long>(done_), static_cast<long long>(total_),
               unit_.c_str(), rate, rate_unit_.c_str(), int(eta) / 60, int(eta) % 60);
  open_line_ = true;
  if (done_ >= total_) {
    std::fprintf(stderr, "(%.1fs)\n", el);
    open_line_ = false;
  }
  std::fflush(stderr);
}

}  // namespace jwm
