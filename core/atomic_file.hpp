// A file written atomically and durably: the content goes to a temporary file beside the
// target, which on commit() is flushed to disk (fsync), renamed over the target, and the
// folder synced, so that after a crash or a kill at any moment the target is either the old
// file or the whole new one. An exception, or destruction without commit(), removes the
// temporary and leaves the old file as it was. The new file keeps the old one's permissions
// (a hard link to the old file keeps the old content).
//
// What the path names decides how it is written:
//  - a regular file, or nothing yet: as above;
//  - a symbolic link: its target (followed to the end of the chain) is replaced as above, and
//    the link stays;
//  - a character or block device or a FIFO (/dev/null, a named pipe): opened and written, with
//    no temporary and no rename, so it stays what it is. Opening a FIFO waits for a reader; a
//    reader that goes away ends the process with SIGPIPE, as for any command-line tool;
//  - an open descriptor of this process (/dev/stdout, /dev/stderr, /dev/fd/N, /proc/self/fd/N,
//    or a link to one): written through a duplicate of that descriptor, at its offset, after
//    what the process printed so far, so that `--out /dev/stdout > log` keeps the log;
//  - a directory, a socket or anything else: an error naming the path.
// Temporary names are "<target>.tmp.<pid>.<n>" (so a target name must leave room for them); a
// writer killed before commit() leaves one behind, which remove_stale_temporaries() clears.
#pragma once

#include <fstream>
#include <memory>
#include <ostream>
#include <string>

namespace batchnav {

class AtomicFile {
 public:
  explicit AtomicFile(const std::string& path);  // throws std::runtime_error naming the path
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  std::ostream& stream() { return out_; }
  // Flushes, checks for write errors, syncs and renames; throws std::runtime_error naming the
  // path on failure (the old file is then intact). `kill_before_rename` names a kill_point
  // (below) between the sync and the rename (nullptr: none).
  void commit(const char* kill_before_rename = nullptr);
  // The file that is written (the symbolic link's target, or the path itself).
  const std::string& target() const { return target_; }

 private:
  std::string path_, target_, tmp_;         // tmp_ empty: written directly (a device or a pipe)
  std::ofstream file_;                      // a temporary, a device or a FIFO
  std::unique_ptr<std::streambuf> fd_buf_;  // or a duplicate of an open descriptor
  std::ostream out_{nullptr};               // writes to one of the two
  bool done_ = false;
};

// Whole-file convenience.
void write_file_atomic(const std::string& path, const std::string& content,
                       const char* kill_before_rename = nullptr);

// Creates `dir` and its parents, each new folder's entry synced to disk.
void create_directories_durable(const std::string& dir);
// fsync of a folder (after files were created, renamed or removed in it); throws
// std::runtime_error naming it, except where the file system cannot sync folders.
void sync_folder(const std::string& dir);

// A test hook: with BATCHNAV_KILL_AT=<point>:<n> in the environment, the process kills itself
// (SIGKILL) the n-th time (from 1) it reaches kill_point(<point>), so that tests stop a run at
// a chosen moment of a write (tests/test_checkpoint.cpp, tests/test_run_folder.cpp). Does
// nothing otherwise.
void kill_point(const char* point);

// Checks up front that `path` can be written as AtomicFile would (its folder exists and is
// writable, it is not a directory): throws std::runtime_error naming the path and the reason,
// so that a command fails before a long run rather than after it.
void check_writable(const std::string& path);

// Removes the "<name>.tmp.<pid>.<n>" files in `dir` whose writer is no longer running (no
// process of this machine has that pid; a folder shared between machines must be locked by the
// caller, core/folder_lock.hpp, so that no other machine's writer is at work in it). With
// `locked`, the caller holds the folder's lock and has written nothing there yet: every such
// file is stale, whatever its pid (in a container each run may be pid 1). Returns how many
// were removed.
int remove_stale_temporaries(const std::string& dir, bool locked = false);

}  // namespace batchnav
