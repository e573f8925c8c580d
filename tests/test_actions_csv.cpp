// envs/actions_csv: the rollout's actions file, read one step at a time. Every bad row must be
// an error that names the file and the line; good files give back exactly the numbers written.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "envs/actions_csv.hpp"

namespace {

using batchnav::ActionsCsv;

// Reads `steps` steps of `envs` envs from `text`, then the rest; the actions, or throws.
std::vector<float> read_all(const std::string& text, int envs, int steps) {
  std::istringstream in(text);
  ActionsCsv csv(in, "a.csv", envs);
  std::vector<float> out(size_t(steps) * envs * 2, -99.0f);
  for (int t = 0; t < steps; ++t) csv.read_step(t, out.data() + size_t(t) * envs * 2);
  csv.finish();
  return out;
}

// The message of the error reading `text` gives ("" if none).
std::string error_of(const std::string& text, int envs, int steps) {
  try {
    read_all(text, envs, steps);
  } catch (const std::exception& e) {
    return e.what();
  }
  return "";
}

#define EXPECT_ERROR(text, envs, steps, where, what)                        \
  do {                                                                      \
    const std::string e_ = error_of(text, envs, steps);                     \
    EXPECT_EQ(e_.rfind(where, 0), 0u) << "error: '" << e_ << "'";           \
    EXPECT_NE(e_.find(what), std::string::npos) << "error: '" << e_ << "'"; \
  } while (0)

TEST(ActionsCsv, ReadsStepsInOrderWithEnvsInAnyOrder) {
  const std::string text =
      "step,env,a0,a1\r\n"
      "0,1,0.25,-0.5\r\n"
      "0,0,1,1\n"
      "\n"
      "# a comment\n"
      " 1 , 0 , 0.125 , +0.75 \n"
      "1,1,0,-1\n";
  const std::vector<float> a = read_all(text, 2, 2);
  const std::vector<float> want = {1.0f, 1.0f, 0.25f, -0.5f, 0.125f, 0.75f, 0.0f, -1.0f};
  EXPECT_EQ(a, want);
}

TEST(ActionsCsv, NumbersReadAsStrtofReadsThem) {
  // The reference: the C library's correctly rounded conversion of the same text.
  const char* texts[] = {"0.1",        "0.3333333333333333333", "1e-3",
                         "0.99999997", "-0.7071067811865476",   "1e-50"};
  for (const char* t : texts) {
    const std::vector<float> a = read_all(std::string("0,0,") + t + "," + t + "\n", 1, 1);
    EXPECT_EQ(a[0], std::strtof(t, nullptr)) << t;
    EXPECT_EQ(a[1], std::strtof(t, nullptr)) << t;
  }
}

TEST(ActionsCsv, RowsBeyondTheStepsAreCheckedButNotUsed) {
  EXPECT_EQ(read_all("0,0,0.5,0\n1,0,0.5,0\n2,0,0.5,0\n", 1, 1).size(), 2u);
  EXPECT_ERROR("0,0,0.5,0\n1,0,0.5,zero\n", 1, 1, "a.csv:2: ", "a1 'zero' is not a number");
  EXPECT_ERROR("0,0,0.5,0\n2,0,0.5,0\n1,0,0.5,0\n", 1, 1,
               "a.csv:3: ", "step 1 comes after step 2 (line 2)");
  EXPECT_ERROR("0,0,0.5,0\n3,0,0.5,0\n3,0,0.5,0\n", 1, 1,
               "a.csv:3: ", "a second row for step 3, env 0 (the first is on line 2)");
  // Beyond the rollout a step may lack envs: those rows are not used.
  EXPECT_EQ(error_of("0,0,0.5,0\n0,1,0.5,0\n5,1,0.5,0\n", 2, 1), "");
}

TEST(ActionsCsv, MissingAndExtraFields) {
  EXPECT_ERROR("0,0,0.5\n", 1, 1, "a.csv:1: ", "expected 4 fields step,env,a0,a1, got '0,0,0.5'");
  EXPECT_ERROR("0,0,0.5,0,1\n", 1, 1, "a.csv:1: ", "expected 4 fields");
  EXPECT_ERROR("0,0,0.5,0,\n", 1, 1, "a.csv:1: ", "expected 4 fields");
  EXPECT_ERROR("step,env,a0,a1\n0,,0.5,0\n", 1, 1, "a.csv:2: ", "expected 4 fields");
}

TEST(ActionsCsv, NumbersThatAreNotNumbersOrDoNotFit) {
  EXPECT_ERROR("0,0,0.5,0\nx,0,0.5,0\n", 1, 1, "a.csv:2: ", "step 'x' is not an integer");
  // On the first line, it is a header.
  EXPECT_EQ(error_of("x,0,0.5,0\n0,0,0.5,0\n", 1, 1), "");
  EXPECT_ERROR("0.5,0,0.5,0\n", 1, 1, "a.csv:1: ", "step '0.5' is not an integer");
  EXPECT_ERROR("0,1e3,0.5,0\n", 1, 1, "a.csv:1: ", "env '1e3' is not an integer");
  EXPECT_ERROR("99999999999999999999,0,0.5,0\n", 1, 1,
               "a.csv:1: ", "step '99999999999999999999' is out of range");
  EXPECT_ERROR("0,-99999999999999999999,0.5,0\n", 1, 1,
               "a.csv:1: ", "env '-99999999999999999999' is out of range");
  EXPECT_ERROR("0,4294967296,0.5,0\n", 2, 1, "a.csv:1: ", "env 4294967296 is outside [0, 1]");
  EXPECT_ERROR("0,0,1e40,0\n", 1, 1, "a.csv:1: ", "a0 '1e40' is out of the range of a float");
  EXPECT_ERROR("0,0,0,-1e39\n", 1, 1, "a.csv:1: ", "a1 '-1e39' is out of the range of a float");
  EXPECT_ERROR("0,0,nan,0\n", 1, 1, "a.csv:1: ", "a0 'nan' is not finite");
  EXPECT_ERROR("0,0,0,-inf\n", 1, 1, "a.csv:1: ", "a1 '-inf' is not finite");
  EXPECT_ERROR("0,0,0,Infinity\n", 1, 1, "a.csv:1: ", "a1 'Infinity' is not finite");
  EXPECT_ERROR("0,0,0.5x,0\n", 1, 1, "a.csv:1: ", "a0 '0.5x' is not a number");
  EXPECT_ERROR("-1,0,0.5,0\n", 1, 1, "a.csv:1: ", "step -1 is negative");
  EXPECT_ERROR("0,3,0.5,0\n", 2, 1, "a.csv:1: ", "env 3 is outside [0, 1]");
  EXPECT_ERROR("0,-1,0.5,0\n", 2, 1, "a.csv:1: ", "env -1 is outside [0, 1]");
}

TEST(ActionsCsv, OrderDuplicatesAndMissingRows) {
  // A step lacking an env, seen when the next step begins.
  EXPECT_ERROR("0,0,0.5,0\n1,0,0.5,0\n1,1,0.5,0\n", 2, 2,
               "a.csv:2: ", "a row for step 1 while step 0 has no row for env 1");
  // ... or at the end of the file.
  EXPECT_ERROR("0,0,0.5,0\n0,1,0.5,0\n1,1,0.5,0\n", 2, 2,
               "a.csv:3: ", "the file ends without a row for step 1, env 0");
  EXPECT_ERROR("step,env,a0,a1\n", 3, 1,
               "a.csv:1: ", "the file ends without a row for step 0, env 0");
  // A step missing altogether.
  EXPECT_ERROR("0,0,0.5,0\n2,0,0.5,0\n", 1, 3,
               "a.csv:2: ", "a row for step 2 while step 1 has no row for env 0");
  // Duplicates, in the step being read and after it was complete.
  EXPECT_ERROR("0,1,0.5,0\n0,1,0.5,0\n0,0,0.5,0\n", 2, 1,
               "a.csv:2: ", "a second row for step 0, env 1 (the first is on line 1)");
  EXPECT_ERROR("0,0,0.5,0\n1,0,0.5,0\n0,0,0.5,0\n", 1, 2,
               "a.csv:3: ", "step 0 comes after step 1 (line 2): the rows must come in step order");
  EXPECT_ERROR("0,0,0.5,0\n0,0,0.5,0\n1,0,0.5,0\n", 1, 2,
               "a.csv:2: ", "a second row for step 0, env 0 (the first is on line 1)");
}

TEST(ActionsCsv, StreamsAHugeRolloutsFirstMissingRowAtOnce) {
  // 10^8 steps asked for, a 3-step file: the reader holds one step and stops at step 3.
  std::istringstream in("0,0,0,0\n1,0,0,0\n2,0,0,0\n");
  ActionsCsv csv(in, "a.csv", 1);
  float a[2];
  std::string error;
  try {
    for (int64_t t = 0; t < 100000000; ++t) csv.read_step(t, a);
  } catch (const std::exception& e) {
    error = e.what();
  }
  EXPECT_EQ(error.rfind("a.csv:3: the file ends without a row for step 3, env 0", 0), 0u) << error;
}

TEST(ActionsCsv, FilesThatCannotBeRead) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("batchnav_actions_" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  std::string e;
  try {
    ActionsCsv csv(dir.string(), 1);
  } catch (const std::exception& x) {
    e = x.what();
  }
  EXPECT_EQ(e, dir.string() + ": is a folder, not an actions file");
  e.clear();
  try {
    ActionsCsv csv((dir / "none.csv").string(), 1);
  } catch (const std::exception& x) {
    e = x.what();
  }
  EXPECT_EQ(e.rfind((dir / "none.csv").string() + ": cannot open the actions file", 0), 0u) << e;
  { std::ofstream((dir / "a.csv").string()) << "0,0,0.5,-0.5\n"; }
  ActionsCsv csv((dir / "a.csv").string(), 1);
  float a[2];
  csv.read_step(0, a);
  EXPECT_EQ(a[0], 0.5f);
  EXPECT_EQ(a[1], -0.5f);
  std::filesystem::remove_all(dir);
}

}  // namespace
