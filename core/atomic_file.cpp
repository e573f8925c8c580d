#include "core/atomic_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ext/stdio_filebuf.h>
#include <filesystem>
#include <iostream>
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

std::string folder_of(const std::string& path) {
  const fs::path parent = fs::path(path).parent_path();
  return parent.empty() ? std::string(".") : parent.string();
}

// fsync of a file or folder by name (EINTR retried); false (errno set) on failure.
bool sync_path(const std::string& path, int flags) {
  const int fd = ::open(path.c_str(), flags | O_CLOEXEC);
  if (fd < 0) return false;
  int rc;
  do rc = ::fsync(fd);
  while (rc != 0 && errno == EINTR);
  const int saved = errno;
  ::close(fd);
  errno = saved;
  return rc == 0;
}

// How a path is written.
enum class Mode {
  kReplace,     // a regular file, or nothing yet: temporary + fsync + rename
  kInPlace,     // a device or a FIFO: opened and written, no rename
  kDescriptor,  // an open descriptor of this process (/dev/stdout, /proc/self/fd/N): appended
};

bool is_descriptor_path(const std::string& p) {
  return p == "/dev/stdout" || p == "/dev/stderr" || p.rfind("/dev/fd/", 0) == 0 ||
         (p.rfind("/proc/", 0) == 0 && p.find("/fd/") != std::string::npos);
}

// The mode, and for kReplace the file that is replaced (the end of any chain of links). Throws
// for what cannot be written as a file.
Mode classify(const std::string& path, std::string& target) {
  if (path.empty()) throw std::runtime_error("an output path is empty");
  // A chain of links through a descriptor path is the descriptor: writing there must not
  // replace, or truncate, a file the shell opened (`--out /dev/stdout > log`).
  fs::path p = path;
  for (int depth = 0;; ++depth) {
    if (is_descriptor_path(p.string())) {
      target = path;
      return Mode::kDescriptor;
    }
    struct stat ls;
    if (::lstat(p.c_str(), &ls) != 0 || !S_ISLNK(ls.st_mode)) break;
    if (depth == 40) fail(path, "too many levels of symbolic links");
    std::error_code ec;
    const fs::path next = fs::read_symlink(p, ec);
    if (ec) fail(path, "cannot read the symbolic link: " + ec.message());
    p = next.is_absolute() ? next : p.parent_path() / next;
  }
  target = p.string();
  struct stat st;
  if (::stat(target.c_str(), &st) != 0) return Mode::kReplace;  // nothing there yet
  if (S_ISDIR(st.st_mode)) fail(path, "is a directory, not a file");
  if (S_ISCHR(st.st_mode) || S_ISBLK(st.st_mode) || S_ISFIFO(st.st_mode)) {
    target = path;
    return Mode::kInPlace;
  }
  if (!S_ISREG(st.st_mode)) fail(path, "is not a regular file, a device or a FIFO");
  return Mode::kReplace;
}

}  // namespace

namespace {

// The descriptor a /dev/stdout, /dev/stderr, /dev/fd/N or /proc/self/fd/N path names (-1: none,
// e.g. another process's descriptor, which is opened by name instead).
int own_descriptor(const std::string& p) {
  if (p == "/dev/stdout") return 1;
  if (p == "/dev/stderr") return 2;
  const std::string own = "/proc/" + std::to_string(::getpid()) + "/fd/";
  for (const std::string& prefix : {std::string("/dev/fd/"), std::string("/proc/self/fd/"), own})
    if (p.rfind(prefix, 0) == 0) {
      const std::string n = p.substr(prefix.size());
      if (!n.empty() && n.size() < 9 &&
          std::all_of(n.begin(), n.end(), [](char c) { return c >= '0' && c <= '9'; }))
        return std::stoi(n);
    }
  return -1;
}

}  // namespace

AtomicFile::AtomicFile(const std::string& path) : path_(path) {
  const Mode mode = classify(path, target_);
  if (mode == Mode::kDescriptor) {
    std::fflush(nullptr);  // what this process printed so far goes first
    std::cout.flush();
    std::cerr.flush();
    const int fd = own_descriptor(target_);
    const int dup_fd = fd >= 0 ? ::fcntl(fd, F_DUPFD_CLOEXEC, 3) : -1;
    if (dup_fd >= 0) {
      // The same open file description: the same offset as the process's own writes to it.
      fd_buf_ = std::make_unique<__gnu_cxx::stdio_filebuf<char>>(dup_fd, std::ios::out);
      out_.rdbuf(fd_buf_.get());
      return;
    }
  }
  if (mode != Mode::kReplace) {
    file_.open(target_,
               std::ios::binary | (mode == Mode::kDescriptor ? std::ios::app : std::ios::out));
    if (!file_) fail(path, "cannot open for writing: " + errno_text());
    out_.rdbuf(file_.rdbuf());
    return;
  }
  tmp_ = target_ + ".tmp." + std::to_string(::getpid()) + "." + std::to_string(g_counter++);
  file_.open(tmp_, std::ios::binary | std::ios::trunc);
  if (!file_) {
    const std::string why = errno_text();
    fail(path, "cannot open for writing (" + folder_of(target_) + "): " + why);
  }
  out_.rdbuf(file_.rdbuf());
  // The new file keeps the old one's permissions (a private file stays private).
  struct stat st;
  if (::stat(target_.c_str(), &st) == 0) ::chmod(tmp_.c_str(), st.st_mode & 07777);
}

AtomicFile::~AtomicFile() {
  if (!done_) {
    file_.close();
    if (!tmp_.empty()) std::remove(tmp_.c_str());
  }
}

void AtomicFile::commit(const char* kill_before_rename) {
  out_.flush();
  bool ok = bool(out_);
  if (file_.is_open()) {
    file_.close();
    ok = ok && !file_.fail();
  }
  fd_buf_.reset();  // closes the duplicate descriptor
  if (!ok) fail(path_, "write failed (disk full?)");
  done_ = true;
  if (tmp_.empty()) return;  // a device, a FIFO or a descriptor: written in place
  done_ = false;             // the destructor removes the temporary if what follows throws
  if (!sync_path(tmp_, O_RDONLY)) fail(path_, "cannot sync the new file to disk: " + errno_text());
  if (kill_before_rename) kill_point(kill_before_rename);
  if (std::rename(tmp_.c_str(), target_.c_str()) != 0)
    fail(path_, "cannot rename the temporary file into place: " + errno_text());
  done_ = true;
  // The rename is durable once the folder is synced.
  sync_folder(folder_of(target_));
}

void write_file_atomic(const std::string& path, const std::string& content,
                       const char* kill_before_rename) {
  AtomicFile f(path);
  f.stream() << content;
  f.commit(kill_before_rename);
}

void sync_folder(const std::string& dir) {
  // Some file systems cannot sync a folder (EINVAL) or open one for reading (EACCES): the
  // files themselves are complete either way.
  if (!sync_path(dir, O_RDONLY | O_DIRECTORY) && errno != EINVAL && errno != EACCES)
    fail(dir, "cannot sync the folder to disk: " + errno_text());
}

void create_directories_durable(const std::string& dir) {
  std::error_code ec;
  const fs::path p = fs::absolute(fs::path(dir), ec);
  if (ec) fail(dir, ec.message());
  // The first existing ancestor: every folder below it is new and its entry must be synced.
  fs::path existing = p;
  while (!existing.empty() && !fs::exists(existing, ec)) existing = existing.parent_path();
  fs::create_directories(p, ec);
  if (ec) fail(dir, "cannot create the folder: " + ec.message());
  if (!fs::is_directory(p, ec)) fail(dir, "exists and is not a folder");
  for (fs::path q = p; !q.empty() && q != existing; q = q.parent_path())
    sync_folder(q.parent_path().string());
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

void check_writable(const std::string& path) {
  std::string target;
  if (classify(path, target) != Mode::kReplace) {
    if (::access(target.c_str(), W_OK) != 0) fail(path, "cannot be written: " + errno_text());
    return;
  }
  const std::string folder = folder_of(target);
  struct stat st;
  if (::stat(folder.c_str(), &st) != 0 || !S_ISDIR(st.st_mode))
    fail(path, "its folder " + folder + " does not exist");
  if (::access(folder.c_str(), W_OK) != 0)
    fail(path, "its folder " + folder + " is not writable: " + errno_text());
  if (::access(target.c_str(), F_OK) == 0 && ::access(target.c_str(), W_OK) != 0)
    fail(path, "cannot be written: " + errno_text());
}

int remove_stale_temporaries(const std::string& dir, bool locked) {
  std::error_code ec;
  int removed = 0;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    // Exactly "<name>.tmp.<pid>.<n>", the names AtomicFile gives its temporaries.
    const std::string name = e.path().filename().string();
    const size_t last = name.rfind('.');
    if (last == std::string::npos || last == 0) continue;
    const size_t mid = name.rfind('.', last - 1);
    if (mid == std::string::npos || mid < 4 || name.compare(mid - 4, 4, ".tmp") != 0) continue;
    const std::string pid_text = name.substr(mid + 1, last - mid - 1),
                      n_text = name.substr(last + 1);
    auto digits = [](const std::string& t) {
      return !t.empty() && t.size() < 12 &&
             std::all_of(t.begin(), t.end(), [](char c) { return c >= '0' && c <= '9'; });
    };
    if (mid == 4 || !digits(pid_text) || !digits(n_text) || !e.is_regular_file(ec)) continue;
    const long pid = std::stol(pid_text);
    if (!locked) {
      if (pid <= 0 || pid == long(::getpid())) continue;           // this process's writers
      if (::kill(pid_t(pid), 0) == 0 || errno == EPERM) continue;  // another live process's
    }
    if (fs::remove(e.path(), ec)) ++removed;
  }
  return removed;
}

}  // namespace batchnav
