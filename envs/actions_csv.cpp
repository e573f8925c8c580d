#include "envs/actions_csv.hpp"

#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <stdexcept>
#include <string_view>

namespace batchnav {

namespace {

std::string_view trim(std::string_view s) {
  const auto space = [](char c) { return c == ' ' || c == '\t'; };
  while (!s.empty() && space(s.front())) s.remove_prefix(1);
  while (!s.empty() && space(s.back())) s.remove_suffix(1);
  return s;
}

// An integer field; "" when it is one, else what is wrong with it.
std::string parse_int(std::string_view text, int64_t& out) {
  std::string_view s = text;
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  if (ec == std::errc::result_out_of_range) return "is out of range";
  if (ec != std::errc() || end != s.data() + s.size() || s.empty()) return "is not an integer";
  return "";
}

// A float field, read as strtof reads it (the nearest float; one too small for a float reads as
// 0 or a subnormal, as strtof gives it); "" when it is one, else what is wrong with it.
std::string parse_float(std::string_view text, float& out) {
  const std::string s(text);
  char* end = nullptr;
  errno = 0;
  out = std::strtof(s.c_str(), &end);
  if (end != s.c_str() + s.size() || s.empty()) return "is not a number";
  if (errno == ERANGE && std::isinf(out)) return "is out of the range of a float (+-3.4e38)";
  if (!std::isfinite(out)) return "is not finite";
  return "";
}

}  // namespace

ActionsCsv::ActionsCsv(const std::string& path, int n_envs) : ActionsCsv(file_, path, n_envs) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw std::runtime_error(path + ": is a folder, not an actions file");
  file_.open(path);
  if (!file_)
    throw std::runtime_error(path + ": cannot open the actions file (" + std::strerror(errno) +
                             ")");
}

ActionsCsv::ActionsCsv(std::istream& in, std::string name, int n_envs)
    : in_(&in),
      name_(std::move(name)),
      n_envs_(n_envs),
      step_of_(size_t(n_envs), -1),
      line_of_(size_t(n_envs), 0) {
  if (n_envs < 1) throw std::invalid_argument("ActionsCsv: n_envs must be >= 1");
}

std::string ActionsCsv::where(int64_t line) const {
  return name_ + ":" + std::to_string(line) + ": ";
}

bool ActionsCsv::next_row(Row& row) {
  std::string text;
  while (std::getline(*in_, text)) {
    ++line_;
    if (!text.empty() && text.back() == '\r') text.pop_back();
    const std::string_view line = trim(text);
    if (line.empty() || line.front() == '#') continue;
    const char c0 = line.front();
    if (header_allowed_ && !(std::isdigit(static_cast<unsigned char>(c0)) || c0 == '-' ||
                             c0 == '+')) {  // a header line
      header_allowed_ = false;
      continue;
    }
    header_allowed_ = false;
    std::string_view f[4];
    int n = 0;
    size_t from = 0;
    for (;;) {
      const size_t comma = line.find(',', from);
      const std::string_view field =
          trim(line.substr(from, comma == std::string_view::npos ? comma : comma - from));
      if (n < 4) f[n] = field;
      ++n;
      if (comma == std::string_view::npos) break;
      from = comma + 1;
    }
    if (n != 4 || f[0].empty() || f[1].empty() || f[2].empty() || f[3].empty())
      throw std::runtime_error(where(line_) + "expected 4 fields step,env,a0,a1, got '" +
                               std::string(line) + "'");
    int64_t env = 0;
    if (std::string e = parse_int(f[0], row.step); !e.empty())
      throw std::runtime_error(where(line_) + "step '" + std::string(f[0]) + "' " + e);
    if (std::string e = parse_int(f[1], env); !e.empty())
      throw std::runtime_error(where(line_) + "env '" + std::string(f[1]) + "' " + e);
    for (int k = 0; k < 2; ++k)
      if (std::string e = parse_float(f[2 + k], row.a[k]); !e.empty())
        throw std::runtime_error(where(line_) + "a" + std::to_string(k) + " '" +
                                 std::string(f[2 + k]) + "' " + e);
    if (row.step < 0)
      throw std::runtime_error(where(line_) + "step " + std::to_string(row.step) + " is negative");
    if (env < 0 || env >= n_envs_)
      throw std::runtime_error(where(line_) + "env " + std::to_string(env) + " is outside [0, " +
                               std::to_string(n_envs_ - 1) + "]");
    if (row.step < last_step_)
      throw std::runtime_error(where(line_) + "step " + std::to_string(row.step) +
                               " comes after step " + std::to_string(last_step_) + " (line " +
                               std::to_string(last_step_line_) +
                               "): the rows must come in step order");
    row.env = int(env);
    row.line = line_;
    last_step_ = row.step;
    last_step_line_ = line_;
    return true;
  }
  if (in_->bad())
    throw std::runtime_error(name_ + ": read error after line " + std::to_string(line_));
  return false;
}

void ActionsCsv::record(const Row& row) {
  const size_t e = size_t(row.env);
  if (step_of_[e] == row.step)
    throw std::runtime_error(where(row.line) + "a second row for step " + std::to_string(row.step) +
                             ", env " + std::to_string(row.env) + " (the first is on line " +
                             std::to_string(line_of_[e]) + ")");
  step_of_[e] = row.step;
  line_of_[e] = row.line;
}

int ActionsCsv::first_missing(int64_t step) const {
  for (int e = 0; e < n_envs_; ++e)
    if (step_of_[size_t(e)] != step) return e;
  return -1;
}

void ActionsCsv::read_step(int64_t step, float* out) {
  if (step != next_step_)
    throw std::logic_error("ActionsCsv::read_step: step " + std::to_string(step) + " asked for, " +
                           std::to_string(next_step_) + " expected");
  ++next_step_;
  const std::string need = " (every step of the rollout needs a row per env, in step order)";
  for (int filled = 0; filled < n_envs_;) {
    Row r;
    if (!next_row(r))
      throw std::runtime_error(where(line_) + "the file ends without a row for step " +
                               std::to_string(step) + ", env " +
                               std::to_string(first_missing(step)) + need);
    if (r.step > step)
      throw std::runtime_error(where(r.line) + "a row for step " + std::to_string(r.step) +
                               " while step " + std::to_string(step) + " has no row for env " +
                               std::to_string(first_missing(step)) + need);
    record(r);  // r.step < step: a second row of the previous step, which record() reports
    out[2 * r.env] = r.a[0];
    out[2 * r.env + 1] = r.a[1];
    ++filled;
  }
}

void ActionsCsv::finish() {
  Row r;
  while (next_row(r)) record(r);
}

}  // namespace batchnav
