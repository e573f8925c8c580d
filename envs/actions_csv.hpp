// The actions of a rollout read from a CSV file (`batchnav rollout --actions FILE`), one step at
// a time, so that memory follows the number of robots, not the number of steps.
//
// The format: rows "step,env,a0,a1" (a0 in [0, 1] -> v = a0 * v_max, a1 in [-1, 1] -> w = a1 *
// w_max; the step clamps them), one per step and env. The rows come in step order: `step`
// never decreases from one row to the next, and the rows of one step may list its envs in any
// order. An optional header line (a first line that does not start with a digit, '-' or '+'),
// empty lines, lines starting with '#' and a '\r' before the newline are skipped; spaces around
// a field are allowed. Every error names the file and the line: a missing or extra field, a
// number that is not one (or overflows: integers beyond 64 bits, floats beyond +-3.4e38), a
// value that is not finite (nan, inf), a negative step, an env outside [0, n_envs), a row out
// of step order, a duplicate (step, env), and a step that lacks an env's row.
#pragma once

#include <cstdint>
#include <fstream>
#include <istream>
#include <string>
#include <vector>

namespace batchnav {

class ActionsCsv {
 public:
  // Opens `path`; throws std::runtime_error naming it if it cannot be read (or is a folder).
  ActionsCsv(const std::string& path, int n_envs);
  // Reads from `in` (which must outlive the reader); `name` is the file name in the messages.
  ActionsCsv(std::istream& in, std::string name, int n_envs);
  ActionsCsv(const ActionsCsv&) = delete;
  ActionsCsv& operator=(const ActionsCsv&) = delete;

  // The actions of `step` (n_envs x 2, env-major: a0, a1 of env 0, then env 1, ...) into `out`.
  // Steps are read in order 0, 1, 2, ...: `step` must be one past the previous call's (the
  // first call's 0). Throws if the file has no row for one of the step's envs, or a bad row.
  void read_step(int64_t step, float* out);

  // Checks the rows after the last step read (they are not used): their fields, envs, order and
  // duplicates, not that every env has a row. Throws on the first bad one.
  void finish();

 private:
  struct Row {
    int64_t step = 0;
    int env = 0;
    float a[2] = {0.0f, 0.0f};
    int64_t line = 0;
  };
  bool next_row(Row& row);  // false at the end of the file
  std::string where(int64_t line) const;
  void record(const Row& row);            // throws if its env already has a row in its step
  int first_missing(int64_t step) const;  // the first env without a row in `step`

  std::ifstream file_;
  std::istream* in_;
  std::string name_;
  int n_envs_;
  int64_t line_ = 0;              // the last line read
  int64_t next_step_ = 0;         // what read_step reads next
  bool header_allowed_ = true;    // until the first row
  int64_t last_step_ = -1;        // the step of the last row read (rows must not go back)
  int64_t last_step_line_ = 0;    // and its line
  std::vector<int64_t> step_of_;  // (n_envs) the step of each env's last row, -1: none
  std::vector<int64_t> line_of_;  // (n_envs) and its line
};

}  // namespace batchnav
