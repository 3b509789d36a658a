// progress.h — the one progress bar of jwm (gen-data, cache, import-droid): one stderr line with rate and ETA.
// defines: ProgressBar
//
// Redraws at most 5 times a second and always at completion; a bar left unfinished (an error unwound the
// loop) ends its line on destruction so the error message starts on a fresh line. Only the caller decides
// who draws (rank 0 under MPI): pass on = false elsewhere.
#pragma once
#include <chrono>
#include <cstdint>
#include <string>

namespace jwm {

class ProgressBar {
 public:
  // "label [####......] done/total unit  rate rate_unit  ETA m:ss"; rate_unit defaults to unit + "/s".
  ProgressBar(bool on, std::string label, int64_t total, std::string unit, std::string rate_unit = "");
  ~ProgressBar();
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;
  void add(int64_t n) { set(done_ + n); }
  void set(int64_t done);
  double seconds() const;  // since construction

 private:
  using clock = std::chrono::steady_clock;
  bool on_;
  std::string label_, unit_, rate_unit_;
  int64_t total_, done_ = 0;
  bool open_line_ = false;
  clock::time_point t0_, last_;
};

}  // namespace jwm
