// config_fields.cpp — the config field table: strict typed reads, JSON output, tree checks.
#include "model/config_fields.h"

#include <fmt/format.h>

#include <cmath>
#include <set>
#include <type_traits>

#include "model/config.h"

namespace jwm {

void config_int_text_check(const std::string& txt, const std::string& where, const std::string& key) {
  std::size_t i = txt.size() > 0 && (txt[0] == '-' || txt[0] == '+') ? 1 : 0;
  bool ok = i < txt.size();
  for (std::size_t k = i; k < txt.size(); ++k) ok = ok && txt[k] >= '0' && txt[k] <= '9';
  JWM_CHECK(ok, "{}: key '{}' = '{}': expected an integer (decimal digits only)", where, key, txt);
  if (txt[i] == '0' && txt.size() > i + 1) {
    // the digits without the leading zeros ("00" → "0": find_first_not_of gives npos there, found by fuzz_model_config)
    const std::size_t nz = txt.find_first_not_of('0', i);
    const std::string digits = nz == std::string::npos ? "0" : txt.substr(nz);
    const std::string sign = txt[0] == '-' && digits != "0" ? "-" : "";
    JWM_FAIL("{}: key '{}' = '{}': expected an integer without leading zeros (YAML 1.1 reads it as octal, "
             "YAML 1.2 as decimal: write {}{} or {}0o{})",
             where, key, txt, sign, digits, sign, digits);
  }
}

void config_field_set(const ConfigField& f, const YAML::Node& v, const std::string& where) {
  const std::string name = f.name();
  try {
    std::visit(
        [&](auto& r) {
          using R = std::decay_t<decltype(r)>;
          if constexpr (std::is_same_v<R, ConfigChoice>) {
            JWM_CHECK(v.IsScalar(), "{}: key '{}' = '{}': expected {}", where, name, YAML::Dump(v), r.expected);
            JWM_CHECK(r.set(v.Scalar()), "{}: key '{}' = '{}': expected {}", where, name, v.Scalar(), r.expected);
          } else if constexpr (std::is_same_v<R, std::vector<double>*>) {
            JWM_CHECK(v.IsSequence(), "{}: key '{}' = '{}': expected a list of numbers", where, name, YAML::Dump(v));
            r->clear();
            for (const auto& x : v) {
              const double d = x.as<double>();
              JWM_CHECK(std::isfinite(d), "{}: key '{}': value {}: expected a finite number", where, name,
                        YAML::Dump(x));
              r->push_back(d);
            }
          } else {
            using T = std::remove_pointer_t<R>;
            JWM_CHECK(v.IsScalar(), "{}: key '{}': expected a single value, got a {}", where, name,
                      v.IsMap() ? "mapping" : v.IsSequence() ? "list" : "null");
            if constexpr (std::is_same_v<T, bool>) {
              *r = v.as<bool>();
            } else if constexpr (std::is_same_v<T, std::string>) {
              *r = v.as<std::string>();
              config_check_text(*r, where, name);
            } else if constexpr (std::is_same_v<T, double>) {
              *r = v.as<double>();  // an unset key may default to NaN ("follow another key"); a set one never is
              JWM_CHECK(std::isfinite(*r), "{}: key '{}' = {}: expected a finite number", where, name, v.Scalar());
            } else {
              // integers: decimal only (refuses `010`, read as octal 8 by yaml-cpp, and 2.5 silently becoming 2)
              config_int_text_check(v.Scalar(), where, name);
              if constexpr (std::is_same_v<T, uint64_t>)
                JWM_CHECK(v.Scalar()[0] != '-', "{}: key '{}' = '{}': expected a non-negative integer", where, name,
                          v.Scalar());
              *r = v.as<T>();
            }
          }
        },
        const_cast<ConfigRef&>(f.ref));
  } catch (const YAML::Exception&) {
    JWM_FAIL("{}: key '{}' = '{}': wrong type", where, name, YAML::Dump(v));
  }
}

nlohmann::json config_field_json(const ConfigField& f) {
  return std::visit(
      [](const auto& r) -> nlohmann::json {
        using R = std::decay_t<decltype(r)>;
        if constexpr (std::is_same_v<R, ConfigChoice>) return r.get();
        else return *r;
      },
      f.ref);
}

void config_fields_read(const std::vector<ConfigField>& fs, const YAML::Node& m, const std::string& section,
                        const std::string& where, const std::vector<std::string>& skip) {
  std::vector<std::string> keys;
  for (const auto& f : fs)
    if (f.section == section) keys.push_back(f.key);
  const std::string in = section.empty() ? where : where + ": " + section;
  std::set<std::string> seen;
  for (const auto& kv : m) {
    const std::string key = config_key(kv.first, in);
    const std::string full = section.empty() ? key : section + "." + key;
    JWM_CHECK(seen.insert(key).second, "{}: key '{}' is given twice (expected each key once)", where, full);
    if (std::find(skip.begin(), skip.end(), key) != skip.end()) continue;
    const ConfigField* f = nullptr;
    for (const auto& x : fs)
      if (x.section == section && x.key == key) f = &x;
    JWM_CHECK(f, "{}: unknown key '{}' (closest valid key: '{}')", where, full,
              (section.empty() ? "" : section + ".") + config_closest_key(key, keys));
    config_field_set(*f, kv.second, where);
  }
}

nlohmann::json config_fields_to_json(const std::vector<ConfigField>& fs) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& f : fs) {
    if (!f.in_json) continue;
    if (f.section.empty()) j[f.key] = config_field_json(f);
    else j[f.section][f.key] = config_field_json(f);
  }
  return j;
}

void config_tree_check(const YAML::Node& root, const std::string& where, int64_t budget) {
  // Iterative walk: a YAML tree nests deeply at no cost to the parser, so no recursion here.
  std::vector<YAML::Node> stack{root};
  int64_t reached = 0;
  while (!stack.empty()) {
    const YAML::Node n = stack.back();
    stack.pop_back();
    JWM_CHECK(++reached <= budget,
              "{}: the YAML expands to more than {} nodes (aliases are counted each time they are used): expected a "
              "config, not an alias bomb",
              where, budget);
    if (n.IsMap()) {
      std::set<std::string> keys;
      for (const auto& kv : n) {
        if (kv.first.IsScalar())
          JWM_CHECK(keys.insert(kv.first.Scalar()).second, "{}: key '{}' is given twice in one mapping (expected each "
                                                           "key once: YAML keeps the last silently)",
                    where, kv.first.Scalar());
        stack.push_back(kv.first);
        stack.push_back(kv.second);
      }
    } else if (n.IsSequence()) {
      for (const auto& x : n) stack.push_back(x);
    }
  }
}

}  // namespace jwm
