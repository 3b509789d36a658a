// fuzz_eval_records.cpp — libFuzzer harness: arbitrary bytes as an episode-records file of `jwm eval` / `jwm sweep`
// (<out>/episodes.r<rank>.jsonl, eval/plan/episode_record.h), parsed on memory as eval_read_records parses each
// file. A record that parses must survive what a resume does with it: written back as its JSON line and read
// again, it is the same record (jwm must be able to read every record it accepted).
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "eval/plan/episode_record.h"
#include "tests/fuzz/fuzz_util.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  jwm::fuzz_expect_clean_failure([&] {
    int64_t complete = -1;
    const auto recs = jwm::episode_records_parse(text, "episodes.r0000.jsonl", &complete);
    if (complete < 0 || complete > int64_t(size) || (complete > 0 && text[std::size_t(complete - 1)] != '\n')) {
      std::fprintf(stderr, "complete_bytes %lld is not the end of a complete line\n", (long long)complete);
      std::abort();
    }
    for (const auto& r : recs) {
      const std::string line = jwm::episode_record_to_json(r).dump() + "\n";
      const auto back = jwm::episode_records_parse(line, "round trip");
      if (back.size() != 1 || jwm::episode_record_to_json(back[0]) != jwm::episode_record_to_json(r)) {
        std::fprintf(stderr, "record of episode %lld does not survive its own JSON line: %s", (long long)r.episode,
                     line.c_str());
        std::abort();
      }
    }
  });
  return 0;
}
