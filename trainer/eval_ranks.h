// eval_ranks.h — evaluation ranks beside training (`jwm train --eval-ranks K`): the last K ranks of the job plan
// with each epoch's checkpoint while the others train, and append one row per evaluated epoch to <run>/eval/epochs.csv.
// defines: EvalRanksOptions, eval_ranks_check, eval_ranks_config, train_with_eval_ranks
//
// Note [Evaluation ranks]: the job's communicator is split into the training ranks (0 .. n−K−1, the
// communicator train_run and its gradient all-reduce see, so the training is bit-identical to an n−K rank run)
// and the evaluation ranks (n−K .. n−1; their own communicator for eval_run's shared episode counter). The
// handover is the checkpoint the trainer writes anyway. First, training rank 0 announces {run dir ready} once it
// holds the run directory (trainer/run_dir.h); the leader writes and reads nothing there before (an end
// announced instead: the directory was refused, nothing to do). Then at each epoch end training rank 0 posts a 16-byte
// non-blocking send {checkpoint, epoch} to the evaluation leader (rank n−K) and goes on — it never waits for
// evaluation. The leader sleeps in iprobe while idle (a blocking receive would spin on a core the trainer needs),
// drains every announcement that arrived, evaluates the newest epoch (saying which it skipped when it fell
// behind) from <run>/checkpoints/epoch-NNNN (kept, so reading it later is safe), and tells the other evaluation
// ranks which epoch to run (or to stop) by a point-to-point message they also wait for asleep. Training rank 0
// ends with {end, ok | stopped}; one message goes back: the evaluation side's status, sent at once when it fails
// (training rank 0 probes for it after every step, and TrainOptions::poll_stop stops training as a preemption
// would) or after the end was handled and the last announced epoch evaluated. Then every rank waits in a
// non-blocking barrier (asleep) and error_agree reports the lowest failing rank's message on all of them
// (Note [Error agreement], comm/comm.h). Messages from one sender on one tag arrive in order, so `end` never
// overtakes an announcement; every message is received exactly once.
#pragma once
#include <string>

#include "comm/comm.h"
#include "eval/plan/episode.h"
#include "trainer/run_config.h"
#include "trainer/train.h"

namespace jwm {

struct EvalRanksOptions {
  int ranks = 0;                 // K: the last K ranks of the job evaluate; 0: every rank trains
  EvalConfig eval;               // what each epoch is evaluated with (eval_ranks_config)
  std::string encoder_weights;   // DINO weights if the checkpoint's encoder needs them
};

// K ≥ 0 and K < world_size (at least one rank trains); one-line error otherwise.
void eval_ranks_check(int k, int world_size);

// The evaluation config of a training run: the run config's `eval` section (null: none), `env` defaulting to the
// cache's environment (cache_env) and `episodes` to 8 (a per-epoch check, not the paper's 96); W^p must fit the
// training window (≤ data.frames − 1). `where` names the source in errors.
EvalConfig eval_ranks_config(const YAML::Node& section, const std::string& cache_env, const RunConfig& rc,
                             const std::string& where);

// Trains on the first world.size() − e.ranks ranks and evaluates on the rest (Note [Evaluation ranks]); with
// e.ranks = 0 it is train_run(world, …). Returns on every rank (the training summary; evaluation ranks get
// an empty one); an error on any rank is thrown on all.
TrainSummary train_with_eval_ranks(const Comm& world, const RunConfig& rc, const TrainOptions& opt,
                                   const EvalRanksOptions& e);

}  // namespace jwm
