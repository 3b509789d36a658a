// reduce_progress.cpp — the names of ReduceProgress (comm/grad_reduce.h), apart from the MPI code so that config
// parsers (fuzzed alone, tests/fuzz) link without MPI.
#include "base/check.h"
#include "comm/grad_reduce.h"

namespace jwm {

ReduceProgress reduce_progress_parse(const std::string& s, const std::string& where) {
  if (s == "calls") return ReduceProgress::calls;
  if (s == "thread") return ReduceProgress::thread;
  JWM_FAIL("{} '{}': expected calls or thread", where, s);
}

const char* reduce_progress_name(ReduceProgress p) { return p == ReduceProgress::calls ? "calls" : "thread"; }

}  // namespace jwm
