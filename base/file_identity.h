// file_identity.h — inputs and outputs compared by file identity (device + inode after resolving links),
// never by path string; inputs checked to be regular files before anything opens (and blocks on) them.
// defines: FileId, file_id, file_check_regular, file_check_not_input, file_check_dir_not_input, file_fsync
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

// fsync a file (dir = false) or a directory (its entries: a rename into it is durable once this returns);
// "<path>: fsync failed: <reason>" on failure. The atomic writers (checkpoints) call it before publishing.
void file_fsync(const std::string& path, bool dir = false);

}  // namespace jwm
