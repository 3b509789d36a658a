// episode_record.cpp — the episode record's JSON line and the records file reader (episode_record.h).
#include "eval/plan/episode_record.h"

#include <fmt/format.h>

#include <cmath>

#include "base/check.h"

namespace jwm {

nlohmann::json episode_record_to_json(const EpisodeRecord& r) {
  return {{"episode", r.episode},         {"seed", r.seed},
          {"init_state", r.init_state},   {"goal_state", r.goal_state},
          {"final_state", r.final_state}, {"success", r.success},
          {"final_dist", r.final_dist},   {"plan_seconds", r.plan_seconds},
          {"episode_seconds", r.episode_seconds}, {"costs", r.costs}};
}

EpisodeRecord episode_record_from_json(const nlohmann::json& j, const std::string& where) {
  EpisodeRecord r;
  try {
    r.episode = j.at("episode").get<int64_t>();
    r.seed = j.at("seed").get<uint32_t>();
    r.init_state = j.at("init_state").get<std::vector<double>>();
    r.goal_state = j.at("goal_state").get<std::vector<double>>();
    r.final_state = j.at("final_state").get<std::vector<double>>();
    r.success = j.at("success").get<bool>();
    r.final_dist = j.at("final_dist").get<double>();
    r.plan_seconds = j.at("plan_seconds").get<double>();
    r.episode_seconds = j.at("episode_seconds").get<double>();
    r.costs = j.at("costs").get<std::vector<std::vector<double>>>();
  } catch (const nlohmann::json::exception& e) {
    JWM_FAIL("{}: bad episode record: {}", where, e.what());
  }
  JWM_CHECK(r.episode >= 0 && std::isfinite(r.final_dist), "{}: episode record {} has a bad index or distance", where,
            r.episode);
  return r;
}

std::vector<EpisodeRecord> episode_records_parse(const std::string& text, const std::string& file,
                                                 int64_t* complete_bytes) {
  std::vector<EpisodeRecord> out;
  std::size_t b = 0;
  int64_t ln = 0;
  for (std::size_t e; (e = text.find('\n', b)) != std::string::npos; b = e + 1) {
    ++ln;
    if (e == b) continue;
    nlohmann::json j;
    try {
      j = nlohmann::json::parse(text.begin() + std::ptrdiff_t(b), text.begin() + std::ptrdiff_t(e));
    } catch (const nlohmann::json::exception& x) {
      JWM_FAIL("{}:{}: not a JSON record: {}", file, ln, x.what());
    }
    out.push_back(episode_record_from_json(j, fmt::format("{}:{}", file, ln)));
  }
  if (complete_bytes) *complete_bytes = int64_t(b);
  return out;
}

}  // namespace jwm
