// actions_csv.cpp — the CSV and number-list parsing of `jwm env-replay` (see actions_csv.h).
#include "eval/actions_csv.h"

#include <cerrno>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "base/check.h"
#include "base/file_identity.h"

namespace jwm {
namespace {

bool parse_number(const std::string& cell, double& v) {
  size_t b = cell.find_first_not_of(" \t\r");
  size_t e = cell.find_last_not_of(" \t\r");
  if (b == std::string::npos) return false;
  const std::string s = cell.substr(b, e - b + 1);
  char* end = nullptr;
  errno = 0;
  v = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size() && errno == 0;
}

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::string cell;
  std::istringstream ss(line);
  while (std::getline(ss, cell, ',')) out.push_back(cell);
  if (!line.empty() && line.back() == ',') out.push_back("");
  return out;
}

}  // namespace

std::vector<double> replay_parse_list(const std::string& text, const std::string& what) {
  std::vector<double> v;
  for (const auto& cell : split(text)) {
    double x;
    JWM_CHECK(parse_number(cell, x), "{} '{}': '{}' is not a number", what, text, cell);
    v.push_back(x);
  }
  JWM_CHECK(!v.empty(), "{}: empty list", what);
  return v;
}

std::vector<double> replay_read_actions(const std::string& path, int width, int64_t& rows) {
  std::istringstream f(file_read_all("--actions", path));
  std::vector<double> out;
  std::string line;
  int64_t lineno = 0;
  rows = 0;
  while (std::getline(f, line)) {
    ++lineno;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const auto cells = split(line);
    std::vector<double> vals;
    bool numeric = true;
    for (const auto& c : cells) {
      double x;
      if (!parse_number(c, x)) {
        numeric = false;
        break;
      }
      vals.push_back(x);
    }
    if (!numeric) {
      JWM_CHECK(rows == 0 && out.empty() && lineno == 1, "{}:{}: expected {} numbers per row, got '{}'", path, lineno,
                width, line);
      continue;  // header
    }
    JWM_CHECK(static_cast<int>(vals.size()) == width,
              "{}:{}: expected {} action values per row (the env's action dim), got {}", path, lineno, width,
              vals.size());
    out.insert(out.end(), vals.begin(), vals.end());
    ++rows;
  }
  JWM_CHECK(rows > 0, "{}: no action rows (expected rows of {} numbers)", path, width);
  return out;
}

}  // namespace jwm
