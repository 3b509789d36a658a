// actions_csv.h — reading `jwm env-replay`'s inputs: a CSV of actions and "x,y,..." number lists. Kept apart
// from the replay itself (no simulator, no OpenCV) so the parser is fuzzed on its own (tests/fuzz/).
// defines: replay_read_actions, replay_parse_list
#pragma once
#include <cstdint>
#include <string>
#include <vector>

namespace jwm {

// Parses a CSV of actions: rows of exactly `width` numbers; a first row that is not numeric is a header.
// Throws naming the file, the line and what was expected. Returns (T, width) row-major.
std::vector<double> replay_read_actions(const std::string& path, int width, int64_t& rows);

// Parses "x,y,..." into numbers (throws naming the flag on a bad value).
std::vector<double> replay_parse_list(const std::string& text, const std::string& what);

}  // namespace jwm
