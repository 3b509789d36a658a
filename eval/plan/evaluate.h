// evaluate.h — a whole evaluation over MPI ranks: dynamic episode assignment, one record per finished episode
// appended at once (resumable), the per-episode table and eval.csv.
// defines: EvalSummary, EvalRunOptions, eval_run, eval_read_records, eval_summarize, eval_summary_csv_header,
//          eval_summary_csv_row
//
// Note [Rank-count-independent evaluation]: episode e's seed depends on (meta.seed, e) only
// (eval_episode_seed) and its planner seeds on (episode seed, replan index), so an episode gives the same record
// on whichever rank runs it; ranks take the next unfinished episode from a shared counter (SharedCounter,
// comm/comm.h), so a slow episode never idles the others. Each rank appends to its own
// <out>/episodes.r<rank>.jsonl (one line per episode, flushed at once); a restart reads every episodes.*.jsonl,
// drops a torn last line, and runs only the missing episodes — with any rank count. A rank that fails (an
// episode, a file) pushes the shared counter past the end and every rank ends with its message (Note [Error
// agreement], comm/comm.h), so the others stop after their current episode instead of waiting for it.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "comm/comm.h"
#include "eval/plan/episode.h"

namespace jwm {

struct EvalSummary {
  int64_t episodes = 0;
  double success = 0, success_se = 0;    // mean and standard error over episodes
  double end_dist = 0, end_dist_se = 0;  // ep_end_dist
  double succ_dist = 0;                  // ep_succ_dist: fraction with end distance below the env's threshold
  double plan_seconds = 0, episode_seconds = 0;  // means per episode
};

struct EvalRunOptions {
  std::string out_dir;         // created if missing
  std::string model;           // model description, recorded in eval_config.json (a resume must match)
  // content identity of the checkpoint evaluated (checkpoint_content_id, data/checkpoint.h), recorded in
  // eval_config.json as "checkpoint": the records in out_dir belong to that checkpoint and that config, whatever
  // path named it (two checkpoints of one architecture have the same `model`). "oracle" for the oracle.
  std::string checkpoint;
  bool progress = false;       // one stderr line per finished episode (rank 0's view of its own)
  int64_t stop_after = -1;     // > 0: each rank stops after this many episodes (tests: an interrupted run)
};

// Runs the episodes of c not yet in o.out_dir (refusing, with one line naming the key that differs, a directory
// whose eval_config.json records another config, model or checkpoint, or that holds records without one), then (rank 0) writes episodes.csv (one row per episode, sorted)
// and eval.csv (the reference's columns). Returns the summary on every rank (over the finished episodes).
EvalSummary eval_run(Comm& comm, const EvalConfig& c, WorldModel& wm, const NormStats& stats, const EvalRunOptions& o);

// Every complete record in dir (all ranks' files), sorted by episode, duplicates dropped.
std::vector<EpisodeRecord> eval_read_records(const std::string& dir);
EvalSummary eval_summarize(const std::vector<EpisodeRecord>& recs, const std::string& env);
std::string eval_summary_csv_header();
std::string eval_summary_csv_row(const EvalSummary& s);

}  // namespace jwm
