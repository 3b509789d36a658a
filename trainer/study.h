// study.h — `jwm study`: a grid of training configurations × training seeds, each trained by `jwm train` and
// evaluated by `jwm eval` as child processes, resumable at every level, aggregated into study.csv, findings.md and a
// bar chart per axis (docs/studies.md).
// defines: StudySpec, StudyCell, StudyPoint, StudyOptions, study_spec_load, study_run
//
// Note [Study cells]: a grid point is one value per axis; a cell is one training (the point's resolved run config
// with one training seed) together with every evaluation of it. Axes on evaluation keys (eval.<key>) do not change
// the run config, so their points share cells: the planner or W^p study trains each seed once. A cell's run
// directory is DIR/runs/<first 16 hex digits of run_config_hash>, claimed by `jwm train` (trainer/run_dir.h); its
// evaluations are DIR/evals/p<point>-s<seed>-e<eval seed>, keyed by the checkpoint's content (eval/plan/evaluate.h).
// So a cell's state is read from disk, never from a log of the runner:
//   * trained: checkpoints/latest is epoch-<optimization.epochs>; otherwise a checkpoint exists: `jwm train
//     --resume`; otherwise a fresh `jwm train` (a run killed before its first checkpoint restarts, run_dir.h);
//   * evaluated: eval_config.json names the final checkpoint's content and every episode has its record;
//     otherwise `jwm eval` resumes from the records there.
// The numbers come from the records alone (eval_summarize), so a study killed anywhere and re-run ends with the
// same study.csv, byte for byte: training resumes bit-exactly, episodes are seeded by index.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "trainer/study_aggregate.h"

namespace jwm {

struct StudySpec {
  std::string path;                          // the spec file (messages)
  std::string name;
  std::string base;                          // base run config (a path as the working directory sees it)
  std::vector<std::string> sets;             // the spec's `set` mapping as key=value, for every cell
  std::vector<StudyAxis> axes;
  std::vector<uint64_t> seeds;               // training.seed of each cell
  int ranks = 1;                             // train.ranks: ranks of each jwm train / jwm eval
  int64_t episodes = 0;                      // evaluation.episodes
  std::vector<uint64_t> eval_seeds;          // evaluation.seeds: the eval's meta.seed
  std::vector<std::string> eval_sets;        // evaluation.set as key=value
  std::vector<std::string> metrics;          // names from study_metric_names()
  std::string hash;                          // content identity: the spec's canonical text + every cell's config
};

struct StudyPoint {
  std::vector<std::string> values;           // one per axis
  std::vector<std::string> train_sets;       // spec sets + training-key axis values (section.key=value)
  std::vector<std::string> eval_sets;        // evaluation.set + eval-key axis values (key=value)
  std::string env;                           // the evaluation's task (eval.env, else the cache's task)
};

struct StudyCell {
  std::size_t point = 0;                     // the first point that trains it
  uint64_t seed = 0;
  std::vector<std::string> train_sets;       // the point's train_sets + training.seed
  std::string config_hash;                   // run_config_hash
  int64_t epochs = 0;
  std::string run_dir;                       // relative to DIR
};

// Reads and checks the spec and every cell's merged config with the real config checks (run config, cache
// compatibility, memory, evaluation config) before anything trains; one line naming the key otherwise.
// points/cells are filled in grid order (point-major, seed-minor).
StudySpec study_spec_load(const std::string& path, std::vector<StudyPoint>& points, std::vector<StudyCell>& cells);

struct StudyOptions {
  std::string spec, out;
  int64_t cell = -1;        // --cell i: only cell i (a Slurm array task), then aggregate if every cell is done
  bool count = false;       // --count: print the number of cells and exit
  std::string launcher = "mpirun -np {ranks}";  // prefix of each jwm train / jwm eval; {ranks} is replaced
  std::string jwm;          // the jwm executable the children run (default: this one)
};

void study_run(const StudyOptions& o);

}  // namespace jwm
