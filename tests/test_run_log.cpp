// learners/run_log.hpp: a log is its header and the rows appended, in order, byte for byte;
// resuming at S keeps the rows with env_steps <= S (a row cut short by a kill and every row
// after S go), hands them back, and appends after them; a missing file or another header is
// an error naming the file; a bad row before rows the checkpoint counts is an error naming the
// file, the line and the field.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <stdexcept>
#include <string>
#include <vector>

#include "learners/run_log.hpp"

using namespace batchnav;
namespace fs = std::filesystem;

namespace {

const char* kHeader = "row,env_steps,value";

struct TempFile {
  std::string path;
  explicit TempFile(const std::string& name)
      : path((fs::temp_directory_path() /
              ("batchnav_runlog_" + name + "_" + std::to_string(::getpid()) + ".csv"))
                 .string()) {
    fs::remove(path);
  }
  ~TempFile() {
    std::error_code ec;
    fs::remove(path, ec);
  }
};

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void write_file(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

}  // namespace

TEST(RunLog, CreateAppendFlushWritesHeaderAndRowsInOrder) {
  TempFile f("create");
  RunLog log;
  log.create(f.path, kHeader);
  log.append("0,8,a");
  log.append("1,8,b");
  log.flush();
  EXPECT_EQ(read_file(f.path), "row,env_steps,value\n0,8,a\n1,8,b\n");
  log.append("2,16,c");
  log.sync();
  EXPECT_EQ(read_file(f.path), "row,env_steps,value\n0,8,a\n1,8,b\n2,16,c\n");
  log.close();
  EXPECT_FALSE(log.is_open());
  // create() replaces an existing file.
  RunLog again;
  again.create(f.path, kHeader);
  again.close();
  EXPECT_EQ(read_file(f.path), "row,env_steps,value\n");
}

TEST(RunLog, ResumeCutsBackToTheCheckpointAndAppendsAfterIt) {
  TempFile f("resume");
  write_file(f.path, "row,env_steps,value\n0,8,a\n1,8,b\n2,16,c\n3,24,d\n4,24,e\n5,32,f\n");
  RunLog log;
  std::vector<std::string> kept;
  const int64_t n =
      log.resume(f.path, kHeader, 24, [&](const std::string& r) { kept.push_back(r); });
  EXPECT_EQ(n, 5);
  EXPECT_EQ(kept, (std::vector<std::string>{"0,8,a", "1,8,b", "2,16,c", "3,24,d", "4,24,e"}));
  EXPECT_EQ(read_file(f.path), "row,env_steps,value\n0,8,a\n1,8,b\n2,16,c\n3,24,d\n4,24,e\n");
  log.append("5,32,g");
  log.close();
  EXPECT_EQ(read_file(f.path),
            "row,env_steps,value\n0,8,a\n1,8,b\n2,16,c\n3,24,d\n4,24,e\n5,32,g\n");

  // Resuming at 0 keeps the header only; at a later step than any row keeps everything.
  RunLog all;
  EXPECT_EQ(all.resume(f.path, kHeader, 1000), 6);
  all.close();
  RunLog none;
  EXPECT_EQ(none.resume(f.path, kHeader, 0), 0);
  none.close();
  EXPECT_EQ(read_file(f.path), "row,env_steps,value\n");
}

TEST(RunLog, ResumeDropsARowCutShortByAKill) {
  // Without a newline; or whole rows that are not log rows (garbage a crash may leave past the
  // last sync) followed by nothing or only rows past the checkpoint.
  const std::vector<std::string> tails = {
      "3,24,d", "3,2", "3", "3,", "3,x,y\n4,124,e\n", "3,24\n", std::string("\0\0\0\n", 4)};
  for (const std::string& tail : tails) {
    SCOPED_TRACE(tail);
    TempFile f("torn");
    write_file(f.path, std::string("row,env_steps,value\n0,8,a\n1,16,b\n") + tail);
    RunLog log;
    EXPECT_EQ(log.resume(f.path, kHeader, 100), 2);
    log.append("2,24,c");
    log.close();
    EXPECT_EQ(read_file(f.path), "row,env_steps,value\n0,8,a\n1,16,b\n2,24,c\n");
  }
}

TEST(RunLog, ABadRowTheCheckpointCountsNamesTheLineAndTheField) {
  struct Case {
    std::string rows, message;
  };
  const std::vector<Case> cases = {
      {"0,8,a\n1,1x6,b\n2,24,c\n", ":3: env_steps (field 2) '1x6' is not a count"},
      {"0,8,a\nabc,16,b\n2,24,c\n", ":3: row (field 1) 'abc' is not a count"},
      {"0,8,a\n1,-16,b\n2,24,c\n", ":3: env_steps (field 2) '-16' is not a count"},
      {"0,8,a,z\n1,16,b\n", ":2: 4 fields, the header has 3"},
      {"0,8,a\n1,16\n2,24,c\n", ":3: 2 fields, the header has 3"},
      {"0,8,a\n1,6,b\n", ":3: env_steps (field 2) 6 is below the previous row's 8"},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.rows);
    TempFile f("bad_row");
    const std::string text = std::string(kHeader) + "\n" + c.rows;
    write_file(f.path, text);
    RunLog log;
    try {
      log.resume(f.path, kHeader, 100);
      ADD_FAILURE() << "no error";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(f.path + c.message), std::string::npos) << e.what();
    }
    EXPECT_EQ(read_file(f.path), text) << "a refused log is left as it was";
  }
}

TEST(RunLog, MissingFileOrAnotherHeaderIsAnErrorNamingTheFile) {
  TempFile f("errors");
  RunLog log;
  try {
    log.resume(f.path, kHeader, 10);
    ADD_FAILURE() << "no error for a missing log";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(f.path), std::string::npos) << e.what();
  }
  write_file(f.path, "other,header\n0,8\n");
  try {
    log.resume(f.path, kHeader, 10);
    ADD_FAILURE() << "no error for another header";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("header"), std::string::npos) << e.what();
  }
  EXPECT_EQ(read_file(f.path), "other,header\n0,8\n") << "a refused log is left as it was";
}
