// A file written atomically and durably: the content goes to a temporary file beside the
// target, which on commit() is flushed to disk (fsync), renamed over the target, and the
// directory synced, so that after a crash or a kill at any moment the target is either the old
// file or the whole new one. An exception, or destruction without commit(), removes the
// temporary and leaves the old file as it was.
//
// What the path names decides how it is written:
//  - a regular file, or nothing yet: as above;
//  - a symbolic link: its target (followed to the end of the chain) is replaced as above, and
//    the link stays;
//  - a character or block device, a FIFO or a socket (/dev/null, /dev/stdout, a pipe): written
//    to directly, with no temporary and no rename, so the device stays what it is;
//  - a directory, or anything else: an error naming the path.
// Temporary names are "<target>.tmp.<pid>.<n>"; a writer killed before commit() leaves one
// behind, which remove_stale_temporaries() clears.
#pragma once

#include <fstream>
#include <string>

namespace batchnav {

class AtomicFile {
 public:
  explicit AtomicFile(const std::string& path);  // throws std::runtime_error naming the path
  ~AtomicFile();
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;

  std::ofstream& stream() { return out_; }
  // Flushes, checks for write errors, syncs and renames; throws std::runtime_error naming the
  // path on failure (the old file is then intact).
  void commit();
  // The file that is written (the symbolic link's target, or the path itself).
  const std::string& target() const { return target_; }

 private:
  std::string path_, target_, tmp_;  // tmp_ empty: written directly (a device or a pipe)
  std::ofstream out_;
  bool done_ = false;
};

// Whole-file convenience.
void write_file_atomic(const std::string& path, const std::string& content);

// Checks up front that `path` can be written as AtomicFile would (its folder exists and is
// writable, it is not a directory): throws std::runtime_error naming the path and the reason,
// so that a command fails before a long run rather than after it.
void check_writable(const std::string& path);

// Removes the "<name>.tmp.<pid>.<n>" files in `dir` that no running process of this machine is
// writing (their pid is gone). Returns how many were removed.
int remove_stale_temporaries(const std::string& dir);

}  // namespace batchnav
