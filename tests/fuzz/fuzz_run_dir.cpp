// fuzz_run_dir.cpp — libFuzzer harness: arbitrary bytes as a run directory's run.json and as its run.lock
// (trainer/run_dir.h, Note [Run directory ownership]), parsed on memory by the pure parsers run_dir_claim and
// RunDirLock use. What parses must survive what jwm does with it: a run.json record written back by
// run_dir_record_to_json and parsed again is the same record; a holder line printed by run_lock_holder_describe
// (what record_holder writes) parses to the same holder.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "tests/fuzz/fuzz_util.h"
#include "trainer/run_dir.h"

namespace {

[[noreturn]] void finding(const char* what, const std::string& detail) {
  std::fprintf(stderr, "%s: %s\n", what, detail.c_str());
  std::abort();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  jwm::fuzz_expect_clean_failure([&] {
    const jwm::RunRecord r = jwm::run_dir_parse_json(bytes, "run.json");
    const std::string again = jwm::run_dir_record_to_json(r).dump(2) + "\n";
    const jwm::RunRecord b = jwm::run_dir_parse_json(again, "round trip");
    if (b.config_hash != r.config_hash || b.cache_path != r.cache_path || b.cache_id != r.cache_id ||
        b.created_pid != r.created_pid || b.created_host != r.created_host || b.created_utc != r.created_utc)
      finding("run.json record does not survive its own JSON", again);
  });
  jwm::fuzz_expect_clean_failure([&] {
    const jwm::RunLockHolder h = jwm::run_dir_parse_lock(bytes, "run.lock");
    const std::string line = jwm::run_lock_holder_describe(h) + "\n";
    const jwm::RunLockHolder b = jwm::run_dir_parse_lock(line, "round trip");
    if (b.pid != h.pid || b.host != h.host || b.since != h.since) finding("holder line does not survive itself", line);
  });
  return 0;
}
