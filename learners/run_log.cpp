#include "learners/run_log.hpp"

#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <stdexcept>

#include "core/atomic_file.hpp"

namespace batchnav {

namespace {

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  const int e = errno;
  throw std::runtime_error(path + ": " + what + (e ? std::string(": ") + std::strerror(e) : ""));
}

// The env_steps column (the second) of a data row; false if the row has none.
bool env_steps_of(const std::string& row, int64_t& out) {
  const size_t a = row.find(',');
  if (a == std::string::npos) return false;
  const size_t b = row.find(',', a + 1);
  const std::string cell =
      row.substr(a + 1, b == std::string::npos ? std::string::npos : b - a - 1);
  if (cell.empty()) return false;
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(cell.c_str(), &end, 10);
  if (errno != 0 || *end != '\0') return false;
  out = v;
  return true;
}

}  // namespace

RunLog::~RunLog() {
  if (f_) std::fclose(f_);
}

void RunLog::create(const std::string& path, const std::string& header) {
  close();
  path_ = path;
  errno = 0;
  f_ = std::fopen(path.c_str(), "w");
  if (!f_) fail(path, "cannot create the log");
  new_entry_ = true;
  append(header.c_str());
}

int64_t RunLog::resume(const std::string& path, const std::string& header, int64_t env_steps,
                       const std::function<void(const std::string&)>& row) {
  close();
  path_ = path;
  std::ifstream in(path, std::ios::binary);
  errno = 0;
  if (!in) fail(path, "cannot read the log to resume");
  std::string line;
  if (!std::getline(in, line) || in.eof() || line != header)
    throw std::runtime_error(path + ": the first line is not the header '" + header +
                             "': not this version's log");
  int64_t keep = int64_t(line.size()) + 1, kept = 0;
  while (std::getline(in, line)) {
    if (in.eof()) break;  // no newline: a row cut short by a kill
    int64_t steps = 0;
    if (!env_steps_of(line, steps) || steps > env_steps) break;
    if (row) row(line);
    keep += int64_t(line.size()) + 1;
    ++kept;
  }
  in.close();
  errno = 0;
  if (::truncate(path.c_str(), off_t(keep)) != 0) fail(path, "cannot cut the log back");
  open_append();
  return kept;
}

void RunLog::open_append() {
  errno = 0;
  f_ = std::fopen(path_.c_str(), "a");
  if (!f_) fail(path_, "cannot open the log to append");
  new_entry_ = false;
}

void RunLog::append(const char* row) {
  if (std::fputs(row, f_) < 0 || std::fputc('\n', f_) == EOF) fail(path_, "write failed");
}

void RunLog::flush() {
  errno = 0;
  if (f_ && std::fflush(f_) != 0) fail(path_, "write failed (disk full?)");
}

void RunLog::sync() {
  if (!f_) return;
  flush();
  errno = 0;
  if (::fsync(::fileno(f_)) != 0 && errno != EINVAL) fail(path_, "fsync failed");
  if (new_entry_) {  // the file's entry in its folder
    const std::filesystem::path folder = std::filesystem::path(path_).parent_path();
    sync_folder(folder.empty() ? "." : folder.string());
  }
  new_entry_ = false;
}

void RunLog::close() {
  if (!f_) return;
  const bool ok = std::fflush(f_) == 0;
  std::fclose(f_);
  f_ = nullptr;
  if (!ok) fail(path_, "write failed (disk full?)");
}

}  // namespace batchnav
