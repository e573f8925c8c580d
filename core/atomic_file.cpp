#include "core/atomic_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <stdexcept>

namespace fs = std::filesystem;

namespace batchnav {

namespace {

std::atomic<unsigned> g_counter{0};

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw std::runtime_error(path + ": " + what);
}

std::string errno_text() {
  return std::strerror(errno);
}

// Follows a chain of symbolic links to the path it ends at (which need not exist yet).
std::string follow_links(const std::string& path) {
  fs::path p = path;
  for (int depth = 0; depth < 40; ++depth) {
    struct stat ls;
    if (::lstat(p.c_str(), &ls) != 0 || !S_ISLNK(ls.st_mode)) return p.string();
    std::error_code ec;
    fs::path next = fs::read_symlink(p, ec);
    if (ec) fail(path, "cannot read the symbolic link: " + ec.message());
    p = next.is_absolute() ? next : p.parent_path() / next;
  }
  fail(path, "too many levels of symbolic links");
}

std::string folder_of(const std::string& path) {
  const fs::path parent = fs::path(path).parent_path();
  return parent.empty() ? std::string(".") : parent.string();
}

// fsync of a file or folder by name; false (errno set) on failure.
bool sync_path(const std::string& path, int flags) {
  const int fd = ::open(path.c_str(), flags | O_CLOEXEC);
  if (fd < 0) return false;
  const bool ok = ::fsync(fd) == 0;
  const int saved = errno;
  ::close(fd);
  errno = saved;
  return ok;
}

// True where the path names something written to in place: a device, a FIFO or a socket.
bool written_in_place(const struct stat& st) {
  return S_ISCHR(st.st_mode) || S_ISBLK(st.st_mode) || S_ISFIFO(st.st_mode) || S_ISSOCK(st.st_mode);
}

}  // namespace

AtomicFile::AtomicFile(const std::string& path) : path_(path) {
  if (path.empty()) throw std::runtime_error("an output path is empty");
  struct stat st;
  if (::stat(path.c_str(), &st) == 0) {  // follows links
    if (S_ISDIR(st.st_mode)) fail(path, "is a directory, not a file");
    if (written_in_place(st)) {
      target_ = path;
      out_.open(path, std::ios::binary | std::ios::out);
      if (!out_) fail(path, "cannot open for writing: " + errno_text());
      return;
    }
    if (!S_ISREG(st.st_mode)) fail(path, "is not a regular file, a device or a pipe");
  }
  target_ = follow_links(path);
  tmp_ = target_ + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(g_counter++);
  out_.open(tmp_, std::ios::binary | std::ios::trunc);
  if (!out_) {
    const std::string why = errno_text();
    fail(path, "cannot open for writing (" + folder_of(target_) + "): " + why);
  }
}

AtomicFile::~AtomicFile() {
  if (!done_) {
    out_.close();
    if (!tmp_.empty()) std::remove(tmp_.c_str());
  }
}

void AtomicFile::commit() {
  out_.flush();
  const bool ok = bool(out_);
  out_.close();
  if (!ok || out_.fail()) fail(path_, "write failed (disk full?)");
  done_ = true;
  if (tmp_.empty()) return;  // a device or a pipe: written in place
  done_ = false;             // the destructor removes the temporary if what follows throws
  if (!sync_path(tmp_, O_RDONLY)) fail(path_, "cannot sync the new file to disk: " + errno_text());
  if (std::rename(tmp_.c_str(), target_.c_str()) != 0)
    fail(path_, "cannot rename the temporary file into place: " + errno_text());
  done_ = true;
  // The rename is durable once the folder is synced (a folder that cannot be opened for
  // reading, on some file systems, cannot be synced: the file itself is complete either way).
  sync_path(folder_of(target_), O_RDONLY | O_DIRECTORY);
}

void write_file_atomic(const std::string& path, const std::string& content) {
  AtomicFile f(path);
  f.stream() << content;
  f.commit();
}

void check_writable(const std::string& path) {
  if (path.empty()) throw std::runtime_error("an output path is empty");
  struct stat st;
  if (::stat(path.c_str(), &st) == 0) {
    if (S_ISDIR(st.st_mode)) fail(path, "is a directory, not a file");
    if (written_in_place(st)) {
      if (::access(path.c_str(), W_OK) != 0) fail(path, "cannot be written: " + errno_text());
      return;
    }
    if (!S_ISREG(st.st_mode)) fail(path, "is not a regular file, a device or a pipe");
  }
  const std::string folder = folder_of(follow_links(path));
  if (::stat(folder.c_str(), &st) != 0 || !S_ISDIR(st.st_mode))
    fail(path, "its folder " + folder + " does not exist");
  if (::access(folder.c_str(), W_OK) != 0)
    fail(path, "its folder " + folder + " is not writable: " + errno_text());
}

int remove_stale_temporaries(const std::string& dir) {
  std::error_code ec;
  int removed = 0;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    const size_t at = name.rfind(".tmp.");
    if (at == std::string::npos || !e.is_regular_file(ec)) continue;
    // "<name>.tmp.<pid>" or "<name>.tmp.<pid>.<n>": the writer's pid.
    const std::string rest = name.substr(at + 5);
    char* end = nullptr;
    const long pid = std::strtol(rest.c_str(), &end, 10);
    if (end == rest.c_str() || (*end != '\0' && *end != '.') || pid <= 0) continue;
    if (pid == ::getpid()) continue;                             // this process's writers
    if (::kill(pid_t(pid), 0) == 0 || errno == EPERM) continue;  // another live process's
    if (fs::remove(e.path(), ec)) ++removed;
  }
  return removed;
}

}  // namespace batchnav
