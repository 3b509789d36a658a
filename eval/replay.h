// replay.h — `jwm env-replay`: step an environment through a CSV of actions from a given state, write the
// visited states (CSV) and optionally the frames (MP4 or PNGs).
// defines: ReplayOptions, replay_run (the CSV reading: eval/actions_csv.h)
#pragma once
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "eval/actions_csv.h"
#include "eval/envs/env.h"

namespace jwm {

struct ReplayOptions {
  std::string env;
  std::vector<double> init_state;  // (S); empty: use seed
  std::optional<uint64_t> seed;    // env.reset(seed) when no init_state is given
  std::string actions_csv;         // one env action per row, optional header row
  std::string out_csv;             // states: header "t,s0,...", rows t = 0..T (T+1 rows)
  std::string frames_mp4;          // optional: OpenCV mp4v video of the T+1 frames
  std::string frames_dir;          // optional: frame_000000.png ... in this directory
  int render_size = -1;            // -1: the env's native size
};

// Validates all inputs before creating any output; outputs appear only complete (written to a
// temporary name, then renamed).
void replay_run(const ReplayOptions& o);

}  // namespace jwm
