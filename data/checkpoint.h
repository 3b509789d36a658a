// checkpoint.h — the model part of a checkpoint directory: what planning and evaluation need to use a trained
// predictor (weights, dimensions, normalization statistics, encoder identity, data geometry).
// defines: ModelCheckpointMeta, ModelCheckpoint, model_checkpoint_write, model_checkpoint_read,
//          checkpoint_checksums_write, checkpoint_checksums_verify, checkpoint_content_id, Unverified,
//          encoder_identity_to_json, encoder_identity_from_json
//
// A directory holds (docs/data-formats.md "Checkpoints"):
//   model.safetensors  predictor weights by official state-dict name; metadata jwm.predictor_config (dimensions)
//   norm_stats.json    data/norm_stats.h (actions and proprio are normalized with these before the predictor)
//   model.json         {"format": "jwm-model-checkpoint", "version": 1, "encoder": {...}, "frameskip", "train_frames",
//                       "epoch", "step", "run_config": {...}}
// The trainer adds its own files (optimizer state, RNG and data position) to the same directory and owns its
// atomic publication (write to a temporary directory, fsync, rename); this module only writes and reads files.
#pragma once
#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "data/norm_stats.h"
#include "model/encoder.h"
#include "model/predictor.h"

namespace jwm {

struct ModelCheckpointMeta {
  EncoderIdentity encoder;     // the frozen encoder whose features the predictor was trained on
  NormStats stats;             // train-split action/proprio statistics
  int frameskip = 1;           // f: env actions per model action
  int train_frames = 0;        // W+1 frames per training slice (the planner's context window must be ≤ W)
  int64_t epoch = 0, step = 0; // epochs completed, optimizer steps taken
  nlohmann::json run_config = nlohmann::json::object();  // the resolved run config it was trained with
};

struct ModelCheckpoint {
  PredictorWeights<float> w;  // inference weights (no gradients); w.cfg is the stored predictor config
  ModelCheckpointMeta meta;
  std::string content_id;     // checkpoint_content_id of the directory read
};

// Writes the three files into the existing directory `dir` and fsyncs each (not the directory: the caller
// publishes the directory). Errors name the file.
void model_checkpoint_write(const std::string& dir, const PredictorWeights<float>& w, const ModelCheckpointMeta& m);

// A checkpoint directory without checksums.json. Every checkpoint jwm writes (and tools/convert_official.py) has
// one, so a missing one is refused: deleting a file must not switch the integrity check off. `--trust-unverified`
// (Unverified::trust) reads it anyway, with the reader's own checks only and a warning on stderr — for
// checkpoints written before checksums existed (2026-12-19) or assembled by hand.
enum class Unverified { refuse, trust };

// The files checksums.json must list in every checkpoint (the model part); the trainer adds its own.
inline const std::vector<std::string> kCheckpointModelFiles{"model.safetensors", "norm_stats.json", "model.json"};

// Reads and validates a checkpoint directory: checksums.json first (checkpoint_checksums_verify, with the model
// files and `also_covered` required to be listed; absent: refused unless unverified == Unverified::trust), then
// format and version, predictor dimensions, every tensor's name and shape, finite weights, statistics whose lengths
// match the predictor (A = frameskip · A_env, Q), and an encoder identity whose grid and width match the predictor.
// One-line errors naming the file and the key.
ModelCheckpoint model_checkpoint_read(const std::string& dir, Unverified unverified = Unverified::refuse,
                                      const std::vector<std::string>& also_covered = {});

// <dir>/checksums.json: the size and Digest64 (base/digest64.h) of every regular file of the checkpoint
// directory but itself, written last (model_checkpoint_write; train_checkpoint_write again after its files).
void checkpoint_checksums_write(const std::string& dir);
// Checks every file checksums.json lists against its size and digest ("digest64", or "sha256" as foreign
// converters write it) and that each of `required` is listed (a writer that left a file out has not protected
// it); one line naming the damaged or unlisted file. False if the directory has no checksums.json, true if all
// match.
bool checkpoint_checksums_verify(const std::string& dir, const std::vector<std::string>& required = kCheckpointModelFiles);

// The content identity of the model a checkpoint directory holds: 16 hex digits, a Digest64 over the name, size
// and Digest64 of model.safetensors, model.json and norm_stats.json — the digests checksums.json records when it
// lists them (model_checkpoint_read has just verified them), else computed from the files. Two directories with
// the same model give the same identity, whatever their names; any changed byte gives another. Results are keyed
// by it (eval_config.json's "checkpoint", eval/plan/evaluate.h), never by a path.
std::string checkpoint_content_id(const std::string& dir);

nlohmann::json encoder_identity_to_json(const EncoderIdentity& id);
EncoderIdentity encoder_identity_from_json(const nlohmann::json& j, const std::string& where);

}  // namespace jwm
