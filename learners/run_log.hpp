// The CSV logs of a training run (episodes.csv, updates.csv, selection.csv), append-only: each
// row goes to the end of its file as it is made and no row is ever rewritten. Every data row's
// second column is env_steps, which never decreases down a file. A run resumed from a
// checkpoint at S env steps cuts each log back to its header and the rows with env_steps <= S
// (the rows a killed run wrote after its checkpoint go, and so does a half-written last row),
// then appends exactly what an uninterrupted run would have: the logs of a resumed run equal an
// uninterrupted run's byte for byte (apart from the wall-clock columns).
//
// Rows sit in the stdio buffer until flush() (the trainer flushes every 30 s) or sync(), which
// also fsyncs the file: the trainer syncs the logs before a checkpoint's manifest, so the rows
// a checkpoint counts are on disk whenever the checkpoint is.
#pragma once

#include <cstdint>
#include <cstdio>
#include <functional>
#include <string>

namespace batchnav {

class RunLog {
 public:
  RunLog() = default;
  ~RunLog();
  RunLog(const RunLog&) = delete;
  RunLog& operator=(const RunLog&) = delete;

  // A new log holding only `header` (an existing file is replaced). Throws std::runtime_error
  // naming the path.
  void create(const std::string& path, const std::string& header);
  // Continues the log at `path` from a checkpoint at `env_steps`: checks the header, cuts the
  // file after the last row with env_steps <= `env_steps` (at the first row past it, or the
  // first that is not a whole row), calls `row` with each row kept (no newline), and returns
  // how many were kept. A whole row that is not a log row (another number of fields than the
  // header, a first or second field, the row's index or env_steps, that is not a count) is cut
  // with the rest as a torn tail (a crash may leave garbage past the last sync) when no row up
  // to `env_steps` follows it. Throws std::runtime_error naming the path when the file is
  // missing or its header is another one, and naming the path, the line and the field when a
  // bad row comes before rows up to `env_steps` (the checkpoint counts those rows: they were
  // synced before it, so the log was edited) or a row's env_steps is below the row before's.
  int64_t resume(const std::string& path, const std::string& header, int64_t env_steps,
                 const std::function<void(const std::string&)>& row = {});

  void append(const char* row);  // one row, without its newline
  void flush();                  // hands the buffered rows to the OS
  void sync();                   // flush(), then fsync: the rows are on disk
  void close();
  bool is_open() const { return f_ != nullptr; }
  const std::string& path() const { return path_; }

 private:
  void open_append();
  std::string path_;
  std::FILE* f_ = nullptr;
  bool new_entry_ = false;  // created by this process: its directory entry needs a sync
};

}  // namespace batchnav
