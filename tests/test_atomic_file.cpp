// core/atomic_file.hpp: the old file survives anything short of commit(), including a full
// disk; links are followed and their target replaced; devices, FIFOs and pipes are written in
// place and stay what they are; directories and missing folders are errors naming the path.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <sys/un.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <stdexcept>
#include <string>
#include <thread>
#include <vector>

#include "core/atomic_file.hpp"
#include "test_helpers.hpp"

namespace fs = std::filesystem;
using namespace batchnav;

namespace {

std::string slurp(const std::string& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

int files_in(const fs::path& dir) {
  int n = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(dir)) ++n;
  return n;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "";
}

}  // namespace

TEST(AtomicFile, ReplacesOnCommitOnlyAndLeavesNoTemporary) {
  tst::TempDir d("batchnav_atomic");
  const std::string p = d / "out.txt";
  write_file_atomic(p, "old");
  {
    AtomicFile f(p);
    f.stream() << "new, never committed";
  }
  EXPECT_EQ(slurp(p), "old");
  EXPECT_EQ(files_in(d.path), 1) << "the temporary is removed";
  write_file_atomic(p, "new");
  EXPECT_EQ(slurp(p), "new");
  EXPECT_EQ(files_in(d.path), 1);
}

TEST(AtomicFile, FollowsSymbolicLinksAndReplacesTheTarget) {
  tst::TempDir d("batchnav_atomic");
  fs::create_directory(d.path / "real");
  const std::string target = d / "real/data.csv";
  write_file_atomic(target, "old");
  fs::create_symlink(d.path / "real/data.csv", d.path / "link1");
  fs::create_symlink("link1", d.path / "link2");  // relative, a chain of two
  write_file_atomic(d / "link2", "via links");
  EXPECT_TRUE(fs::is_symlink(d.path / "link1"));
  EXPECT_TRUE(fs::is_symlink(d.path / "link2"));
  EXPECT_EQ(slurp(target), "via links");
  // A dangling link: the file it names is created.
  fs::create_symlink("real/new.csv", d.path / "dangling");
  write_file_atomic(d / "dangling", "created");
  EXPECT_TRUE(fs::is_symlink(d.path / "dangling"));
  EXPECT_EQ(slurp(d / "real/new.csv"), "created");
}

TEST(AtomicFile, DevicesAndFifosAreWrittenInPlace) {
  write_file_atomic("/dev/null", "discarded");
  struct stat st;
  ASSERT_EQ(stat("/dev/null", &st), 0);
  EXPECT_TRUE(S_ISCHR(st.st_mode)) << "/dev/null is still a device";
  tst::TempDir d("batchnav_atomic");
  // A device node of our own (needs root or CAP_MKNOD; skipped where not permitted).
  const std::string node = d / "null_node";
  if (mknod(node.c_str(), S_IFCHR | 0666, makedev(1, 3)) == 0) {
    write_file_atomic(node, "to the null device");
    ASSERT_EQ(stat(node.c_str(), &st), 0);
    EXPECT_TRUE(S_ISCHR(st.st_mode)) << "the node is still a device";
    fs::create_symlink(node, d.path / "node_link");
    write_file_atomic(d / "node_link", "through a link");
    ASSERT_EQ(stat(node.c_str(), &st), 0);
    EXPECT_TRUE(S_ISCHR(st.st_mode));
  }
  const std::string fifo = d / "fifo";
  ASSERT_EQ(mkfifo(fifo.c_str(), 0600), 0);
  std::string got;
  std::atomic<bool> read_done{false};
  std::thread reader([&] {
    got = slurp(fifo);
    read_done = true;
  });
  EXPECT_NO_THROW(check_writable(fifo));
  write_file_atomic(fifo, "through the pipe");
  // Had the write gone elsewhere, the reader would still wait for a writer: give it one, so
  // that the test fails instead of hanging.
  for (int k = 0; k < 500 && !read_done; ++k)
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  if (!read_done) {
    const int fd = open(fifo.c_str(), O_WRONLY | O_NONBLOCK);
    if (fd >= 0) close(fd);
  }
  reader.join();
  EXPECT_EQ(got, "through the pipe");
  ASSERT_EQ(stat(fifo.c_str(), &st), 0);
  EXPECT_TRUE(S_ISFIFO(st.st_mode));
}

TEST(AtomicFile, AFullDeviceIsAWriteError) {
  if (access("/dev/full", W_OK) != 0) GTEST_SKIP() << "no /dev/full";
  const std::string m = error_of([] { write_file_atomic("/dev/full", std::string(1 << 16, 'x')); });
  EXPECT_NE(m.find("/dev/full: write failed"), std::string::npos) << m;
}

// A disk that fills up after 1000 bytes (the file-size limit of a child process): the commit
// fails with a message, the old file is intact and no temporary is left.
TEST(AtomicFile, DiskFullKeepsTheOldFile) {
  tst::TempDir d("batchnav_atomic");
  const std::string p = d / "state.bin";
  write_file_atomic(p, "the old content");
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    signal(SIGXFSZ, SIG_IGN);
    struct rlimit lim {
      1000, 1000
    };
    setrlimit(RLIMIT_FSIZE, &lim);
    const std::string m = error_of([&] { write_file_atomic(p, std::string(100000, 'y')); });
    _exit(m.find(p + ": write failed") != std::string::npos ? 0 : 3);
  }
  int status = 0;
  waitpid(child, &status, 0);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0) << "the child did not see the write error";
  EXPECT_EQ(slurp(p), "the old content");
  EXPECT_EQ(files_in(d.path), 1);
}

TEST(AtomicFile, DirectoriesAndMissingFoldersAreErrorsNamingThePath) {
  tst::TempDir d("batchnav_atomic");
  std::string m = error_of([&] { write_file_atomic(d.path.string(), "x"); });
  EXPECT_NE(m.find(d.path.string() + ": is a directory"), std::string::npos) << m;
  const std::string missing = d / "no/such/folder/out.csv";
  m = error_of([&] { write_file_atomic(missing, "x"); });
  EXPECT_NE(m.find(missing + ": cannot open for writing"), std::string::npos) << m;
  m = error_of([&] { check_writable(missing); });
  EXPECT_NE(m.find("does not exist"), std::string::npos) << m;
  m = error_of([&] { check_writable(d.path.string()); });
  EXPECT_NE(m.find("is a directory"), std::string::npos) << m;
  EXPECT_NO_THROW(check_writable(d / "fine.json"));
  EXPECT_NO_THROW(check_writable("/dev/null"));
  EXPECT_EQ(files_in(d.path), 0) << "check_writable writes nothing";
}

TEST(AtomicFile, StaleTemporariesOfDeadWritersAreRemoved) {
  tst::TempDir d("batchnav_atomic");
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) _exit(0);
  waitpid(child, nullptr, 0);  // a pid that no longer runs
  const std::string dead = d / ("checkpoint.json.tmp." + std::to_string(child) + ".0");
  const std::string mine = d / ("updates.csv.tmp." + std::to_string(getpid()) + ".3");
  // Names that only look like temporaries: a user's files, left alone.
  const std::vector<std::string> users = {
      d / ("episodes.csv.tmp." + std::to_string(child)), d / "results.tmp.2024.csv",
      d / "model.tmp.99999", d / "notes.tmp.txt", d / (".tmp." + std::to_string(child) + ".1")};
  for (const auto& p : users) std::ofstream(p) << "user data";
  for (const auto& p : {dead, mine}) std::ofstream(p) << "partial";
  EXPECT_EQ(remove_stale_temporaries(d.path.string()), 1);
  EXPECT_FALSE(fs::exists(dead));
  EXPECT_TRUE(fs::exists(mine)) << "this process's own writer is left alone";
  for (const auto& p : users) EXPECT_TRUE(fs::exists(p)) << p;
}

TEST(AtomicFile, KeepsTheOldFilesPermissions) {
  tst::TempDir d("batchnav_atomic");
  const std::string p = d / "private.yaml";
  write_file_atomic(p, "secret: 1\n");
  ASSERT_EQ(chmod(p.c_str(), 0600), 0);
  write_file_atomic(p, "secret: 2\n");
  struct stat st;
  ASSERT_EQ(stat(p.c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 0777, 0600u);
}

// `--out /dev/stdout > log`: the output is appended to the log after what was printed before,
// which stays; the log is not replaced.
TEST(AtomicFile, StdoutRedirectedToAFileIsAppendedTo) {
  tst::TempDir d("batchnav_atomic");
  const std::string log = d / "log.txt";
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    dup2(fd, 1);
    std::printf("printed before\n");
    write_file_atomic("/dev/stdout", "the file's content\n");
    std::printf("printed after\n");
    std::fflush(stdout);
    _exit(0);
  }
  int status = 0;
  waitpid(child, &status, 0);
  ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  EXPECT_EQ(slurp(log), "printed before\nthe file's content\nprinted after\n");
}

TEST(AtomicFile, LinkLoopsSocketsAndUnwritableFilesAreErrors) {
  tst::TempDir d("batchnav_atomic");
  fs::create_symlink("b", d.path / "a");
  fs::create_symlink("a", d.path / "b");
  std::string m = error_of([&] { write_file_atomic(d / "a", "x"); });
  EXPECT_NE(m.find("too many levels of symbolic links"), std::string::npos) << m;
  const std::string sock = d / "sock";
  const int fd = socket(AF_UNIX, SOCK_STREAM, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::snprintf(addr.sun_path, sizeof addr.sun_path, "%s", sock.c_str());
  if (fd >= 0 && bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0) {
    m = error_of([&] { write_file_atomic(sock, "x"); });
    EXPECT_NE(m.find(sock + ": is not a regular file, a device or a FIFO"), std::string::npos) << m;
    m = error_of([&] { check_writable(sock); });
    EXPECT_NE(m.find("is not a regular file"), std::string::npos) << m;
  }
  if (fd >= 0) close(fd);
  // A relative path with no folder part is written in the working folder.
  const fs::path cwd = fs::current_path();
  fs::current_path(d.path);
  write_file_atomic("plain.txt", "here");
  fs::current_path(cwd);
  EXPECT_EQ(slurp(d / "plain.txt"), "here");
}
