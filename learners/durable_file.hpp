// Durable file writes for checkpoints and run logs. A write that only renames a temporary file
// into place (core/atomic_file.hpp) survives a killed process, but not a power cut: the data
// and the new directory entry may still sit in the page cache. Here every file is fsynced
// before its rename and its directory after it, so once a call returns, what it wrote is on
// disk.
//
// A test hook: with BATCHNAV_KILL_AT=<point>:<n> in the environment, the process kills itself
// (SIGKILL) the n-th time (from 1) it reaches kill_point(<point>), so that tests can stop a run
// at a chosen moment of a checkpoint write (tests/test_checkpoint.cpp).
#pragma once

#include <string>

namespace batchnav {

// fsync of a file or a directory; throws std::runtime_error naming the path.
void fsync_path(const std::string& path);
// fsync of the directory that holds `path`.
void fsync_parent(const std::string& path);
// Creates `dir` (and its parents) and makes the new entries durable.
void create_directories_durable(const std::string& dir);

// Renames `from` to `to` durably: fsync(from), fsync(its directory), rename, fsync(directory).
void rename_durable(const std::string& from, const std::string& to);
// Writes `content` to a temporary file beside `path`, then rename_durable's it into place.
// `kill_before_rename` names the kill_point between the two (nullptr: none).
void write_file_durable(const std::string& path, const std::string& content,
                        const char* kill_before_rename = nullptr);

// The test hook (see above). Does nothing unless BATCHNAV_KILL_AT names `point`.
void kill_point(const char* point);

}  // namespace batchnav
