// episode_record.h — one finished evaluation episode as `jwm eval` and `jwm sweep` record it: a JSON line of
// <out>/episodes.r<rank>.jsonl (Note [Rank-count-independent evaluation], evaluate.h), and the reader of those files.
// defines: EpisodeRecord, episode_record_to_json, episode_record_from_json, episode_records_parse
// Only base/ and nlohmann::json below it, so the fuzz harness tests/fuzz/fuzz_eval_records.cpp links it alone.
#pragma once
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace jwm {

struct EpisodeRecord {
  int64_t episode = -1;
  uint32_t seed = 0;
  std::vector<double> init_state, goal_state, final_state;
  bool success = false;
  double final_dist = 0;    // ‖Δ‖ over the env's success coordinates (Wall, PointMaze xy; Push-T agent+block xy;
                            // tabletop hand xyz), raw env units
  double plan_seconds = 0;  // wall time inside the planners, summed over replans
  double episode_seconds = 0;
  std::vector<std::vector<double>> costs;  // per replan: lowest cost of each planner iteration
};
nlohmann::json episode_record_to_json(const EpisodeRecord& r);
// Fails (one line naming `where`) on a missing key, a wrong type, a negative index or a non-finite distance.
EpisodeRecord episode_record_from_json(const nlohmann::json& j, const std::string& where);
// The records of one records file's text: every complete line ('\n'-terminated) parsed; a torn last line (the
// writer was killed mid-write) is ignored and *complete_bytes (if given) is where it starts. Errors name
// file:line.
std::vector<EpisodeRecord> episode_records_parse(const std::string& text, const std::string& file,
                                                 int64_t* complete_bytes = nullptr);

}  // namespace jwm
