// file_identity.h — inputs and outputs compared by file identity (device + inode after resolving links),
// never by path string; inputs checked to be regular files before anything opens (and blocks on) them, and one
// checked open that every reader of a file goes through.
// defines: FileId, file_id, file_check_regular, file_open_read, file_read_all, file_check_not_input,
//          file_check_dir_not_input, file_check_dir_disjoint, file_fsync
#pragma once
#include <cstdint>
#include <initializer_list>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace jwm {

struct FileId {
  uint64_t dev = 0, ino = 0;
  bool operator==(const FileId&) const = default;
};

// stat() (follows symlinks); nullopt when the path does not exist.
std::optional<FileId> file_id(const std::string& path);

// Throws "<what> <path>: ..." unless path names an existing regular file (after links): a FIFO, a
// directory or a device is refused before open(), which would block forever on a FIFO.
void file_check_regular(const std::string& what, const std::string& path);

// The one checked open for reading (Note [Checked open]): opens path read-only and non-blocking, so that a FIFO
// opens at once instead of waiting forever for a writer, then checks on the open descriptor (no window between
// check and open) that it is a regular file, and restores blocking mode. Returns the descriptor; the caller
// closes it. "<what> <path>: cannot open: <reason>" or "<what> <path>: is a FIFO: expected a regular file".
int file_open_read(const std::string& what, const std::string& path);

// The whole content of the regular file at path, opened by file_open_read; every read checked
// ("<what> <path>: read failed: <reason>").
std::string file_read_all(const std::string& what, const std::string& path);

// Refuses an output that is (or whose temporary "<out><suffix>" is) the same file as any input. Inputs
// are {option name, path} pairs; empty paths are skipped. Outputs that do not exist yet cannot alias.
void file_check_not_input(const std::string& out_what, const std::string& out,
                          std::initializer_list<std::pair<const char*, std::string>> inputs,
                          std::initializer_list<const char*> temp_suffixes = {".partial"});

// For a command that writes the files `names` into the directory out_dir: refuses an out_dir that is an
// input directory itself (e.g. `jwm eval --out` naming the --checkpoint directory) and any out_dir/name
// (or its ".partial") that is the same file as an input. Inputs may be files or directories.
void file_check_dir_not_input(const std::string& out_what, const std::string& out_dir,
                              const std::vector<std::string>& names,
                              const std::vector<std::pair<std::string, std::string>>& inputs);

// Refuses an output directory that is the directory `in_dir`, lies inside it, or contains it (compared by identity:
// every existing ancestor of out_dir, resolved as mkdir -p would resolve it, against in_dir, and every ancestor of
// in_dir against out_dir): `eval --out ck/sub/..` or `--out ck/results` would write into the checkpoint, and
// `sweep --out run/checkpoints` would write its cells into each one. Empty or missing in_dir: nothing to refuse.
void file_check_dir_disjoint(const std::string& out_what, const std::string& out_dir, const std::string& in_what,
                             const std::string& in_dir);

// fsync a file (dir = false) or a directory (its entries: a rename into it is durable once this returns);
// "<path>: fsync failed: <reason>" on failure. The atomic writers (checkpoints) call it before publishing.
void file_fsync(const std::string& path, bool dir = false);

}  // namespace jwm
