// predictor_io.cpp — safetensors save/load of predictor weights (see predictor_io.h).
#include "model/predictor_io.h"

#include <fmt/format.h>

#include "base/check.h"
#include "model/safetensors.h"

namespace jwm {

void predictor_save(const std::string& path, const PredictorWeights<float>& w,
                    const std::map<std::string, std::string>& extra_metadata) {
  std::vector<StWrite> ts;
  for (const auto& e : w.table.entries)
    ts.push_back({e.name, "F32", e.shape, w.params.data() + e.offset, e.numel * int64_t(sizeof(float))});
  auto md = extra_metadata;
  md["jwm.predictor_config"] = predictor_config_to_json(w.cfg).dump();
  md["format"] = "pt";
  safetensors_write(path, ts, md);
}

int predictor_load(const std::string& path, PredictorWeights<float>& w, bool require_config) {
  SafetensorsFile f(path);
  auto it = f.metadata().find("jwm.predictor_config");
  if (it != f.metadata().end()) {
    const PredictorConfig stored =
        predictor_config_from_json(nlohmann::json::parse(it->second), path + " (metadata jwm.predictor_config)");
    const auto a = predictor_config_to_json(stored), b = predictor_config_to_json(w.cfg);
    for (auto kv = b.begin(); kv != b.end(); ++kv)
      JWM_CHECK(a.contains(kv.key()) && a.at(kv.key()) == kv.value(),
                "{}: checkpoint predictor {} = {} but the configured model has {} = {}", path, kv.key(),
                a.contains(kv.key()) ? a.at(kv.key()).dump() : "(absent)", kv.key(), kv.value().dump());
  } else {
    JWM_CHECK(!require_config, "{}: no jwm.predictor_config in the metadata: not a jwm predictor checkpoint", path);
  }
  for (const auto& e : w.table.entries) {
    const StTensor* t = f.find(e.name);
    JWM_CHECK(t, "{}: tensor '{}' of shape {} expected by the configured model is missing", path, e.name,
              st_shape_str(e.shape));
    JWM_CHECK(t->shape == e.shape, "{}: tensor '{}' has shape {} but the configured model expects {}", path, e.name,
              st_shape_str(t->shape), st_shape_str(e.shape));
    f.read_f32(e.name, w.params.data() + e.offset, e.shape);
  }
  int unused = 0;
  for (const auto& t : f.tensors())
    if (!w.table.find(t.name)) ++unused;
  return unused;
}

}  // namespace jwm
