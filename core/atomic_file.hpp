// A file written atomically: the content goes to a temporary file beside the target, which is
// renamed over the target only on commit(). A crash or an exception leaves the old file intact
// and removes the temporary.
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
  void commit();  // flushes, checks for write errors, renames; throws on failure

 private:
  std::string path_, tmp_;
  std::ofstream out_;
  bool done_ = false;
};

// Whole-file convenience.
void write_file_atomic(const std::string& path, const std::string& content);

}  // namespace batchnav
