// cli_checks.h — the one shared range checker for command-line options: strict parsing (no saturation of
// "99999999999999999999", no "1e23" for an integer, no "nan"/"inf"), explicit bounds, never clamping.
// defines: cli_parse_int, cli_parse_real, cli_int_in, cli_real_in
//
// Attach with ->check(cli_int_in(lo, hi)) / ->check(cli_real_in(lo, hi)). CLI11 runs the check on the raw
// string before converting, so a value that passes converts exactly; a failure is one line naming the
// option, the value and the accepted range.
#pragma once
#include <CLI/CLI.hpp>
#include <fmt/format.h>

#include <charconv>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <optional>
#include <string>

namespace jwm {

inline std::optional<int64_t> cli_parse_int(const std::string& s) {
  int64_t v = 0;
  const char* b = s.data();
  const char* e = s.data() + s.size();
  if (b != e && *b == '+') ++b;
  auto [p, ec] = std::from_chars(b, e, v);
  if (ec != std::errc() || p != e || b == e) return std::nullopt;
  return v;
}

inline std::optional<double> cli_parse_real(const std::string& s) {
  if (s.empty() || std::isspace(static_cast<unsigned char>(s[0]))) return std::nullopt;
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(s.c_str(), &end);
  if (end != s.c_str() + s.size() || errno == ERANGE || !std::isfinite(v)) return std::nullopt;
  return v;
}

// `also` is one extra accepted value outside [lo, hi], e.g. -1 for "the default".
inline CLI::Validator cli_int_in(int64_t lo, int64_t hi, std::optional<int64_t> also = std::nullopt) {
  const std::string range = also ? fmt::format("[{}, {}] or {}", lo, hi, *also) : fmt::format("[{}, {}]", lo, hi);
  return CLI::Validator(
      [lo, hi, also, range](std::string& s) -> std::string {
        const auto v = cli_parse_int(s);
        if (!v) return fmt::format("'{}' is not an integer in {} (not an integer, or beyond int64)", s, range);
        if ((*v < lo || *v > hi) && v != also) return fmt::format("{} is out of range: expected an integer in {}", *v, range);
        return "";
      },
      "INT in " + range);
}

inline CLI::Validator cli_real_in(double lo, double hi, std::optional<double> also = std::nullopt) {
  const std::string range = also ? fmt::format("[{}, {}] or {}", lo, hi, *also) : fmt::format("[{}, {}]", lo, hi);
  return CLI::Validator(
      [lo, hi, also, range](std::string& s) -> std::string {
        const auto v = cli_parse_real(s);
        if (!v) return fmt::format("'{}' is not a finite number in {}", s, range);
        if ((*v < lo || *v > hi) && v != also) return fmt::format("{} is out of range: expected a number in {}", *v, range);
        return "";
      },
      "REAL in " + range);
}

}  // namespace jwm
