// subprocess.h — running a shell command and reading its output (the benches' PyTorch references and probes).
// defines: subprocess_capture
//
// jwm's main() blocks SIGTERM and SIGUSR1 in every thread (Note [Stop signals], base/stop_signals.h), and a child
// inherits its parent's signal mask across exec. Debian's /bin/sh (dash) clears the mask when it starts, but bash
// — /bin/sh on RHEL-family clusters — keeps it: a popen() child there could be stopped by Slurm only with SIGKILL,
// after KillWait. The child started here gets an empty mask, whatever the shell.
#pragma once

#include <string>

namespace jwm {

// Runs `shell -c cmd` (stdin and stderr shared with jwm), appends its stdout to out; returns waitpid()'s status
// (0: exited with 0), or −1 if it could not be started.
int subprocess_capture(const std::string& cmd, std::string& out, const char* shell = "/bin/sh");

}  // namespace jwm
