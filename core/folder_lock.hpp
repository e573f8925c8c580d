// An exclusive lock on a folder, held by one process at a time: flock(2) on a file "lock" in
// the folder, which also holds the holder's PID for the message a second process gets. The lock
// goes with the process (a kill -9 releases it); the file stays and is reused.
#pragma once

#include <string>

namespace batchnav {

class FolderLock {
 public:
  // Locks `dir` (which must exist). Throws std::runtime_error naming the folder and, where
  // another process holds the lock, its PID ("... is in use by process 1234").
  // `what` says what the lock is for, in that message ("a training run").
  FolderLock(const std::string& dir, const std::string& what);
  ~FolderLock();
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;

  static constexpr const char* kFileName = "lock";

 private:
  int fd_ = -1;
};

}  // namespace batchnav
