// stop_signals.h — SIGTERM and SIGUSR1, how Slurm and mpirun stop a job, without interrupting computation.
// defines: stop_signals_route, stop_signals_arm, stop_signals_disarm, stop_signals_received, StopSignalsArmed
//
// Note [Stop signals]: a signal delivered to a thread pushes its frame (with the xsave area, ~3 KB) below that
// thread's rsp. oneDNN's generated f32 GEMM kernels point rsp into a heap workspace while they run (Debian's
// oneDNN 2.7; fixed upstream in uxlfoundation/oneDNN PR 4855), so a stop signal landing in one wrote its frame over
// the heap: `mpirun … jwm train --eval-ranks 2` then died in free() or a std::map walk after SIGUSR1, about one
// run in five (tests/cli/test_train_eval_ranks.sh in CI). So jwm's main() routes the two signals: it blocks them
// before any thread exists — every later thread (MPI's, OpenMP's, the loader's) inherits the mask — and one thread
// takes them with sigwait(). No compute thread is ever interrupted by them.
//
// Disarmed, a stop signal does what it would have done unrouted: the process dies of it. Armed (a training run,
// evaluation ranks), it is recorded for stop_signals_received() and the process goes on. A handler is installed
// too, for a thread that existed before routing, and for programs that never route (it then runs on whichever
// thread the kernel picks: the old, unsafe behaviour). A signal ignored at startup (SIG_IGN) stays ignored.
// Children inherit the blocked mask across exec: subprocess_capture (base/subprocess.h) unblocks it for theirs; the
// HDF5 probe (fork without exec) never waits for a signal.
#pragma once

namespace jwm {

void stop_signals_route();   // in main(), before any thread is started; once
void stop_signals_arm();     // record stop signals instead of dying of them; clears the last one recorded
void stop_signals_disarm();  // undoes one arm (arms nest)
int stop_signals_received(); // the last stop signal recorded since the last arm, 0 if none

// Armed for its lifetime: a training run (it checkpoints and exits after the step a signal arrived in), evaluation
// ranks (no new epoch after one).
class StopSignalsArmed {
 public:
  StopSignalsArmed() { stop_signals_arm(); }
  ~StopSignalsArmed() { stop_signals_disarm(); }
  StopSignalsArmed(const StopSignalsArmed&) = delete;
  StopSignalsArmed& operator=(const StopSignalsArmed&) = delete;
};

}  // namespace jwm
