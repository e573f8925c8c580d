#include "core/folder_lock.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <chrono>
#include <cstring>
#include <stdexcept>
#include <thread>

namespace batchnav {

FolderLock::FolderLock(const std::string& dir, const std::string& what) {
  if (dir.empty()) throw std::runtime_error("a folder to lock is needed (the path is empty)");
  const std::string path = dir + "/" + kFileName;
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0)
    throw std::runtime_error(dir + ": cannot create the lock file " + path + ": " +
                             std::strerror(errno));
  // A holder that was just killed may still be exiting (its descriptors close last): a short
  // wait lets `kill -9 PID; batchnav train --resume D` in a script find the folder free.
  int rc = -1, err = 0;
  for (int tries = 0; tries < 50; ++tries) {
    rc = ::flock(fd_, LOCK_EX | LOCK_NB);
    err = errno;
    if (rc == 0 || err != EWOULDBLOCK) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (rc != 0) {
    char buf[256] = {};
    const ssize_t got = ::pread(fd_, buf, sizeof buf - 1, 0);
    ::close(fd_);
    fd_ = -1;
    if (err != EWOULDBLOCK)
      throw std::runtime_error(dir + ": cannot lock " + path + ": " + std::strerror(err));
    // The file's first line: "<pid> <what the holder does>".
    std::string line = got > 0 ? std::string(buf, size_t(got)) : std::string();
    line = line.substr(0, line.find('\n'));
    const size_t space = line.find(' ');
    const std::string pid = line.substr(0, space);
    const bool known = !pid.empty() && pid.find_first_not_of("0123456789") == std::string::npos;
    const std::string doing = known && space != std::string::npos ? line.substr(space + 1) : "";
    throw std::runtime_error(
        dir + " is in use by " + (known ? "process " + pid : std::string("another process")) +
        (doing.empty() ? "" : " (" + doing + ")") + ", so it cannot be used for " + what +
        "; wait for that to finish or stop it first");
  }
  const std::string me = std::to_string(::getpid()) + " " + what + "\n";
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, me.data(), me.size(), 0) != ssize_t(me.size())) {
    // The lock holds without the PID; only a second process's message loses it.
  }
}

FolderLock::~FolderLock() {
  if (fd_ >= 0) ::close(fd_);  // releases the flock
}

}  // namespace batchnav
