// replay.h — `jwm env-replay`: step an environment through a CSV of actions from a given state, write the
// visited states (CSV) and optionally the frames (MP4 or PNGs).
// defines: ReplayOptions, replay_read_actions, replay_run
#pragma once
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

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

// Parses a CSV of actions: rows of exactly `width` numbers; a first row that is not numeric is a header.
// Throws naming the file, the line and what was expected. Returns (T, width) row-major.
std::vector<double> replay_read_actions(const std::string& path, int width, int64_t& rows);

// Parses "x,y,..." into numbers (throws naming the flag on a bad value).
std::vector<double> replay_parse_list(const std::string& text, const std::string& what);

// Validates all inputs before creating any output; outputs appear only complete (written to a
// temporary name, then renamed).
void replay_run(const ReplayOptions& o);

}  // namespace jwm
