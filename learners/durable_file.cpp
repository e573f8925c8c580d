#include "learners/durable_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <stdexcept>

namespace fs = std::filesystem;

namespace batchnav {

namespace {

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  const int e = errno;
  throw std::runtime_error(path + ": " + what + ": " + std::strerror(e));
}

std::string parent_of(const std::string& path) {
  const fs::path p = fs::path(path).parent_path();
  return p.empty() ? std::string(".") : p.string();
}

}  // namespace

void fsync_path(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) fail(path, "cannot open to fsync");
  // EINVAL: a file system that cannot sync this kind of file (some do not sync directories);
  // nothing more can be done there.
  if (::fsync(fd) != 0 && errno != EINVAL) {
    const int e = errno;
    ::close(fd);
    errno = e;
    fail(path, "fsync failed");
  }
  ::close(fd);
}

void fsync_parent(const std::string& path) {
  fsync_path(parent_of(path));
}

void create_directories_durable(const std::string& dir) {
  std::error_code ec;
  fs::path p = fs::absolute(fs::path(dir), ec);
  if (ec) throw std::runtime_error(dir + ": " + ec.message());
  // The first existing ancestor: every directory below it is new and its entry must be synced.
  fs::path existing = p;
  while (!existing.empty() && !fs::exists(existing)) existing = existing.parent_path();
  fs::create_directories(p, ec);
  if (ec) throw std::runtime_error(dir + ": cannot create the folder: " + ec.message());
  for (fs::path q = p; !q.empty() && q != existing; q = q.parent_path()) fsync_parent(q.string());
}

void rename_durable(const std::string& from, const std::string& to) {
  fsync_path(from);
  fsync_parent(to);
  if (std::rename(from.c_str(), to.c_str()) != 0) fail(to, "cannot rename " + from + " into place");
  fsync_parent(to);
}

void write_file_durable(const std::string& path, const std::string& content,
                        const char* kill_before_rename) {
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail(tmp, "cannot open for writing");
  size_t done = 0;
  while (done < content.size()) {
    const ssize_t w = ::write(fd, content.data() + done, content.size() - done);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      const int e = errno;
      ::close(fd);
      std::remove(tmp.c_str());
      errno = e;
      fail(tmp, "write failed (disk full?)");
    }
    done += size_t(w);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    const int e = errno;
    std::remove(tmp.c_str());
    errno = e;
    fail(tmp, "fsync failed");
  }
  if (kill_before_rename) kill_point(kill_before_rename);
  try {
    rename_durable(tmp, path);
  } catch (...) {
    std::remove(tmp.c_str());
    throw;
  }
}

void kill_point(const char* point) {
  // Parsed once: "<point>:<n>".
  static const struct Hook {
    std::string point;
    long n = 0;
    Hook() {
      const char* e = std::getenv("BATCHNAV_KILL_AT");
      if (!e) return;
      const char* colon = std::strrchr(e, ':');
      if (!colon) return;
      point.assign(e, size_t(colon - e));
      n = std::strtol(colon + 1, nullptr, 10);
    }
  } hook;
  if (hook.n <= 0 || hook.point != point) return;
  static std::atomic<long> seen{0};
  if (++seen == hook.n) ::raise(SIGKILL);
}

}  // namespace batchnav
