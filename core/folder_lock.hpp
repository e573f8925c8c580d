// An exclusive lock on a folder, held by one process at a time: flock(2) on the file
// ".batchnav.lock" in the folder, which also holds the holder's PID and purpose for the
// message a second process gets. The lock goes with the open file: a kill -9 of the holder releases
// it (unless the holder forked children that still hold the descriptor; it is opened
// close-on-exec). The file stays and is reused; deleting it while it is held lets a second process
// in. flock is local to one machine on some network file systems (older NFS): folders shared
// between machines need each machine's processes to write apart (the sweeps give each trial a
// folder).
#pragma once

#include <string>

namespace batchnav {

class FolderLock {
 public:
  // Locks `dir` (which must exist), waiting up to 1 s for a holder that is exiting. Throws
  // std::runtime_error naming the folder and, where another process holds the lock, its PID ("...
  // is in use by process 1234"). `what` says what the lock is for ("a training run"): it is written
  // into the lock file with the PID, so that a second process's message says what holds the folder
  // and what it wanted
  // ("D is in use by process 1234 (a training run), so it cannot be used for an evaluation").
  FolderLock(const std::string& dir, const std::string& what);
  ~FolderLock();
  FolderLock(const FolderLock&) = delete;
  FolderLock& operator=(const FolderLock&) = delete;

  static constexpr const char* kFileName = ".batchnav.lock";

 private:
  int fd_ = -1;
};

}  // namespace batchnav
