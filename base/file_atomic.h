// file_atomic.h — outputs published whole or not at all: written as "<path>.partial", fsynced, renamed over <path>,
// and the directory fsynced, so that a crash, a full disk or a failed write leaves <path> as it was (or absent) and
// never half-written. The one home of this pattern: every writer of a file or directory jwm publishes uses it.
// defines: file_partial_path, file_publish, file_write_atomic, file_append
#pragma once
#include <string>
#include <string_view>

namespace jwm {

// "<path>.partial": the temporary a writer fills before file_publish (input/output checks compare it too).
std::string file_partial_path(const std::string& path);

// Makes the finished temporary `tmp` (a file, or with dir = true a directory and its entries) durable and puts it
// in place of path: fsync(tmp), rename(tmp, path), fsync(the directory of path). One-line errors naming path; a
// failed rename of a file removes tmp.
void file_publish(const std::string& tmp, const std::string& path, bool dir = false);

// Writes bytes to file_partial_path(path) with every write checked ("<tmp>: write failed: <reason>", e.g. ENOSPC),
// then file_publish. On failure the temporary is removed and path is left untouched.
void file_write_atomic(const std::string& path, std::string_view bytes);

// Appends bytes to the log at path (created if missing) in one checked write(2) with O_APPEND, closed and checked
// before returning: a failed write is "<path>: write failed: <reason>", never a silently lost record, and a kill
// leaves at most one torn last line. A FIFO or another non-regular file at path is refused, not waited on.
void file_append(const std::string& path, std::string_view bytes);

}  // namespace jwm
