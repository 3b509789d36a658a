// config_fields.h — the one schema style of every config section: a table of (section, key, typed pointer) rows
// that drives YAML parsing, JSON output and the unknown-key / duplicate-key / wrong-type errors.
// defines: ConfigChoice, ConfigRef, ConfigField, config_choice, config_field_set, config_field_json,
//          config_fields_read, config_fields_to_json, config_int_text_check, config_tree_check
//
// Used by the predictor config (model/config.cpp), the run config (trainer/run_config.cpp) and the eval config
// (eval/plan/episode.cpp). Values are read strictly: integers are decimal without leading zeros (`010` is octal 8
// to YAML 1.1 and 10 to YAML 1.2: refused, not guessed), reals are finite, strings valid UTF-8, and an enum is
// parsed into its type here, once, at config load (nothing downstream compares strings).
#pragma once
#include <yaml-cpp/yaml.h>

#include <cctype>
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <variant>
#include <vector>

#include "base/check.h"

namespace jwm {

// An enum key: set parses a name (false: not one of `expected`), get names the current value.
struct ConfigChoice {
  std::function<bool(const std::string&)> set;
  std::function<std::string()> get;
  std::string expected;  // "fp32 or bf16"
};

// The choice of enum *p among `values`, spelled by the enum's own name function (one home for each spelling:
// extending an enum is one value in its name function and one in the table row). fold_case: names match in any
// case (the objective's L2 / l2).
template <class E, class Name>
ConfigChoice config_choice(E* p, std::vector<E> values, Name name, bool fold_case = false) {
  auto fold = [fold_case](std::string s) {
    if (fold_case)
      for (auto& ch : s) ch = char(std::tolower(static_cast<unsigned char>(ch)));
    return s;
  };
  std::string expected;
  for (std::size_t i = 0; i < values.size(); ++i)
    expected += (i == 0 ? "" : i + 1 == values.size() ? " or " : ", ") + std::string(name(values[i]));
  return ConfigChoice{[p, values, name, fold](const std::string& s) {
                        for (const E v : values)
                          if (fold(name(v)) == fold(s)) return *p = v, true;
                        return false;
                      },
                      [p, name] { return std::string(name(*p)); }, expected};
}

using ConfigRef =
    std::variant<double*, int64_t*, int*, uint64_t*, bool*, std::string*, std::vector<double>*, ConfigChoice>;

struct ConfigField {
  std::string section;  // "" for a flat section (predictor, eval); written as section.key in messages and JSON
  std::string key;
  ConfigRef ref;
  bool in_json = true;  // false: not part of the section's JSON record (e.g. a budget that does not change results)
  std::string name() const { return section.empty() ? key : section + "." + key; }
};

// Sets f from v, or throws "<where>: key '<section.key>' = <v>: expected …".
void config_field_set(const ConfigField& f, const YAML::Node& v, const std::string& where);
nlohmann::json config_field_json(const ConfigField& f);

// Reads every key of the mapping `m` (section `section` of the table) into its field: an unknown key names the
// closest valid one, a key given twice is an error (yaml-cpp keeps both and the last would win). Keys in `skip`
// are left to the caller (read already).
void config_fields_read(const std::vector<ConfigField>& fs, const YAML::Node& m, const std::string& section,
                        const std::string& where, const std::vector<std::string>& skip = {});
// The JSON object of the table's in_json fields: {section: {key: value}} (flat sections: {key: value}).
nlohmann::json config_fields_to_json(const std::vector<ConfigField>& fs);

// Throws unless `txt` is a decimal integer (optional sign, no leading zeros, no 0x/0o, no exponent).
void config_int_text_check(const std::string& txt, const std::string& where, const std::string& key);

// The whole YAML tree `root` of `where` is a config: at most `budget` nodes reached, aliases counted each time
// they are reached (an alias bomb of a few hundred bytes reaches 10^10: refused here, within a second), and no
// mapping with a key given twice, at any depth.
void config_tree_check(const YAML::Node& root, const std::string& where, int64_t budget = 100000);

}  // namespace jwm
