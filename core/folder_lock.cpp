#include "core/folder_lock.hpp"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <stdexcept>

namespace batchnav {

FolderLock::FolderLock(const std::string& dir, const std::string& what) {
  if (dir.empty()) throw std::runtime_error("a folder to lock is needed (the path is empty)");
  const std::string path = dir + "/" + kFileName;
  fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd_ < 0)
    throw std::runtime_error(dir + ": cannot create the lock file " + path + ": " +
                             std::strerror(errno));
  if (::flock(fd_, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    char buf[32] = {};
    const ssize_t got = ::pread(fd_, buf, sizeof buf - 1, 0);
    ::close(fd_);
    fd_ = -1;
    if (err != EWOULDBLOCK)
      throw std::runtime_error(dir + ": cannot lock " + path + ": " + std::strerror(err));
    const std::string pid = got > 0 ? std::string(buf, size_t(got)) : std::string();
    const std::string holder = pid.empty() || pid[0] < '0' || pid[0] > '9'
                                   ? std::string("another process")
                                   : "process " + pid.substr(0, pid.find_first_of("\n "));
    throw std::runtime_error(dir + " is in use by " + holder + " (" + what +
                             "); wait for it to finish or stop it first");
  }
  const std::string me = std::to_string(::getpid()) + "\n";
  if (::ftruncate(fd_, 0) != 0 || ::pwrite(fd_, me.data(), me.size(), 0) != ssize_t(me.size())) {
    // The lock holds without the PID; only a second process's message loses it.
  }
}

FolderLock::~FolderLock() {
  if (fd_ >= 0) ::close(fd_);  // releases the flock
}

}  // namespace batchnav
