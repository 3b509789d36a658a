// subprocess.h — running a shell command and reading its output (the benches' PyTorch references and probes).
// defines: subprocess_capture, subprocess_run
//
// jwm's main() blocks SIGTERM and SIGUSR1 in every thread (Note [Stop signals], base/stop_signals.h), and a child
// inherits its parent's signal mask across exec. Debian's /bin/sh (dash) clears the mask when it starts, but bash
// — /bin/sh on RHEL-family clusters — keeps it: a popen() child there could be stopped by Slurm only with SIGKILL,
// after KillWait. The child started here gets an empty mask, whatever the shell.
#pragma once

#include <functional>
#include <string>
#include <vector>

namespace jwm {

// Runs `shell -c cmd` (stdin and stderr shared with jwm), appends its stdout to out; returns waitpid()'s status
// (0: exited with 0), or −1 if it could not be started.
int subprocess_capture(const std::string& cmd, std::string& out, const char* shell = "/bin/sh");

// Runs argv (argv[0] looked up on PATH) with its stdout and stderr appended to log_path and stdin from /dev/null,
// in jwm's process group (a terminal's ^C or a kill of the group reaches it). Every 100 ms it calls
// stop_requested; the first time that returns true the child is sent SIGTERM (mpirun forwards it to its ranks, and
// `jwm train` checkpoints and exits 0), and the child is waited for. Returns waitpid()'s status, or −1 if it could
// not be started (errno's text in *error when given).
int subprocess_run(const std::vector<std::string>& argv, const std::string& log_path,
                   const std::function<bool()>& stop_requested, std::string* error = nullptr);

}  // namespace jwm
