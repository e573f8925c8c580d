#include "learners/run_log.hpp"

#include <unistd.h>

#include <algorithm>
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

size_t fields_of(const std::string& row) {
  return size_t(std::count(row.begin(), row.end(), ',')) + 1;
}

// Field k (from 0) of a row.
std::string field(const std::string& row, int k) {
  size_t a = 0;
  for (int i = 0; i < k; ++i) a = row.find(',', a) + 1;
  const size_t b = row.find(',', a);
  return row.substr(a, b == std::string::npos ? std::string::npos : b - a);
}

// What is wrong with data row `row` of a log with `header` ("" when nothing): it must have the
// header's fields, and its first two (the row's index and env_steps) must be counts, the second
// going to `steps`.
std::string row_problem(const std::string& row, const std::string& header, int64_t& steps) {
  if (fields_of(row) != fields_of(header))
    return std::to_string(fields_of(row)) + " fields, the header has " +
           std::to_string(fields_of(header));
  for (int k = 0; k < 2; ++k) {
    const std::string cell = field(row, k);
    errno = 0;
    char* end = nullptr;
    steps = std::strtoll(cell.c_str(), &end, 10);
    if (cell.empty() || errno != 0 || *end != '\0' || steps < 0)
      return field(header, k) + " (field " + std::to_string(k + 1) + ") '" + cell +
             "' is not a count";
  }
  return "";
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
  int64_t keep = int64_t(line.size()) + 1, kept = 0, line_no = 1, previous = 0;
  auto at = [&](int64_t n) { return path + ":" + std::to_string(n) + ": "; };
  std::string bad;  // the first whole row that is not a log row: the cut, unless rows follow
  int64_t bad_line = 0;
  while (std::getline(in, line)) {
    if (in.eof()) break;  // no newline: a row cut short by a kill
    ++line_no;
    int64_t steps = 0;
    const std::string problem = row_problem(line, header, steps);
    if (!problem.empty()) {
      if (bad.empty()) bad = problem, bad_line = line_no;
      continue;
    }
    if (!bad.empty()) {
      // A good row up to the checkpoint after a bad one: the bad one was inside the part the
      // checkpoint counts (synced before it), not a torn tail.
      if (steps <= env_steps)
        throw std::runtime_error(at(bad_line) + bad + ": the log was edited or corrupted");
      continue;
    }
    if (steps < previous)
      throw std::runtime_error(at(line_no) + "env_steps (field 2) " + std::to_string(steps) +
                               " is below the previous row's " + std::to_string(previous) +
                               ": the log was edited or corrupted");
    previous = steps;
    if (steps > env_steps) break;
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
