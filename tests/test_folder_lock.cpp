// core/folder_lock.hpp: one holder at a time, the second told the holder's PID; a holder killed
// with SIGKILL releases the lock.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <stdexcept>
#include <string>

#include "core/folder_lock.hpp"
#include "test_helpers.hpp"

namespace fs = std::filesystem;
using namespace batchnav;

namespace {

std::string lock_error(const std::string& dir) {
  try {
    FolderLock again(dir, "an evaluation");
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(FolderLock, SecondHolderIsRefusedWithTheHoldersPid) {
  tst::TempDir d("batchnav_lock");
  const std::string dir = d.path.string();
  {
    FolderLock lock(dir, "a training run");
    const std::string m = lock_error(dir);  // a second lock in this process conflicts too
    EXPECT_NE(m.find(dir + " is in use by process " + std::to_string(getpid()) +
                     " (a training run), so it cannot be used for an evaluation"),
              std::string::npos)
        << m;
    // And in another process.
    const pid_t child = fork();
    ASSERT_GE(child, 0);
    if (child == 0)
      _exit(lock_error(dir).find("process " + std::to_string(getppid())) != std::string::npos ? 0
                                                                                              : 3);
    int status = 0;
    waitpid(child, &status, 0);
    EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  }
  EXPECT_EQ(lock_error(dir), "") << "released when the holder goes";
}

TEST(FolderLock, AKilledHolderReleasesTheLock) {
  tst::TempDir d("batchnav_lock");
  const std::string dir = d.path.string();
  int ready[2];
  ASSERT_EQ(pipe(ready), 0);
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    FolderLock lock(dir, "a training run");
    (void)!write(ready[1], "x", 1);
    pause();
    _exit(0);
  }
  char c;
  ASSERT_EQ(read(ready[0], &c, 1), 1);
  EXPECT_NE(lock_error(dir).find("process " + std::to_string(child)), std::string::npos);
  kill(child, SIGKILL);
  waitpid(child, nullptr, 0);
  EXPECT_EQ(lock_error(dir), "");
  close(ready[0]);
  close(ready[1]);
}

TEST(FolderLock, AnEmptyPathIsAnError) {
  try {
    FolderLock lock("", "a training run");
    ADD_FAILURE() << "locked an empty path";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("the path is empty"), std::string::npos) << e.what();
  }
}

TEST(FolderLock, MissingFolderIsAnError) {
  try {
    FolderLock lock("/nonexistent/batchnav/run", "a training run");
    ADD_FAILURE() << "locked a folder that does not exist";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/batchnav/run: cannot create the lock"),
              std::string::npos)
        << e.what();
  }
}
