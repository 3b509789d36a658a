// predictor_io.h — predictor weights to and from safetensors, by official state-dict name.
// defines: predictor_save, predictor_load
//
// The file's metadata carries "jwm.predictor_config" (JSON, docs/predictor.md keys) so dimensions travel with
// the weights. Loading checks the stored config against the configured one and every tensor's name and shape,
// failing on the first mismatch with both shapes. Files converted from the official PyTorch checkpoints (keys
// as in predictor.state_dict() with "module." stripped, proprio encoder prefixed "proprio_encoder.") load by
// name; extra keys (e.g. optimizer state, decoders) are ignored with a note, missing ones are an error.
#pragma once
#include <map>
#include <string>

#include "model/predictor.h"

namespace jwm {

void predictor_save(const std::string& path, const PredictorWeights<float>& w,
                    const std::map<std::string, std::string>& extra_metadata = {});

// Returns the number of tensors in the file that the model does not use.
int predictor_load(const std::string& path, PredictorWeights<float>& w, bool require_config = false);

}  // namespace jwm
