// bench/bench_learners: the learner rows' JSON (learner_json) and its reader (read_torch_rows),
// which takes bench/torch_learners.py's array or a `batchnav bench --json` file. The
// measurements themselves are not run here (no speed is asserted in a unit test).
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "bench/bench_learners.hpp"

namespace {

using namespace batchnav;

class LearnerRows : public ::testing::Test {
 protected:
  void SetUp() override {
    dir = std::filesystem::temp_directory_path() /
          ("batchnav_learner_rows_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
  }
  void TearDown() override { std::filesystem::remove_all(dir); }
  std::string write(const std::string& name, const std::string& text) {
    const std::string p = (dir / name).string();
    std::ofstream(p) << text;
    return p;
  }
  std::string error_of(const std::string& p) {
    try {
      read_torch_rows(p);
    } catch (const std::exception& e) {
      return e.what();
    }
    return "";
  }
  std::filesystem::path dir;
};

std::vector<LearnerRow> some_rows() {
  LearnerRow d, p, i;
  d.algo = "ddpg", d.network = "mlp400-300", d.minibatch = 100, d.updates_per_s = 512.5;
  p.impl = "pytorch", p.algo = "ppo", p.network = "residual", p.minibatch = 8000, p.epoch_s = 0.07;
  p.blas = "OpenBLAS 0.3.21";
  i.algo = "inference", i.network = "mlp400-300", i.minibatch = 4096, i.threads = 2;
  i.samples_per_s = 5.25e5;
  return {d, p, i};
}

TEST_F(LearnerRows, JsonHasEachAlgosFigureOnly) {
  const nlohmann::ordered_json j = learner_json(some_rows());
  ASSERT_EQ(j.size(), 3u);
  EXPECT_EQ(j[0].dump(),
            R"({"impl":"batchnav","algo":"ddpg","network":"mlp400-300","minibatch":100,)"
            R"("threads":1,"updates_per_s":512.5})");
  EXPECT_EQ(j[1]["epoch_s"], 0.07);
  EXPECT_FALSE(j[1].contains("updates_per_s"));
  EXPECT_EQ(j[2]["samples_per_s"], 5.25e5);
  EXPECT_EQ(j[2]["threads"], 2);
}

TEST_F(LearnerRows, ReadBackFromABenchJsonFile) {
  const std::vector<LearnerRow> rows = some_rows();
  const std::string p = write("bench.json", bench_json({}, "m", learner_json(rows)));
  const std::vector<LearnerRow> back = read_torch_rows(p);
  ASSERT_EQ(back.size(), rows.size());
  for (size_t k = 0; k < rows.size(); ++k) {
    EXPECT_EQ(back[k].impl, rows[k].impl);
    EXPECT_EQ(back[k].algo, rows[k].algo);
    EXPECT_EQ(back[k].network, rows[k].network);
    EXPECT_EQ(back[k].minibatch, rows[k].minibatch);
    EXPECT_EQ(back[k].threads, rows[k].threads);
    EXPECT_EQ(back[k].updates_per_s, rows[k].updates_per_s);
    EXPECT_EQ(back[k].epoch_s, rows[k].epoch_s);
    EXPECT_EQ(back[k].samples_per_s, rows[k].samples_per_s);
  }
}

TEST_F(LearnerRows, ReadsTheTorchScriptsArray) {
  // As bench/torch_learners.py writes it: its sgemm row and extra fields, which are skipped.
  const std::string p = write("torch.json", R"([
    {"impl": "pytorch", "torch_version": "1.13", "malloc": "tuned", "algo": "sgemm",
     "network": "1024x1024", "minibatch": 1024, "threads": 1, "gflops": 90.5, "blas": "x"},
    {"impl": "pytorch", "algo": "ddpg", "network": "mlp400-300", "minibatch": 64, "threads": 1,
     "updates_per_s": 329.0, "blas": "OpenBLAS 0.3.21 core=Haswell", "windows": [320, 329, 331]},
    {"algo": "ppo", "network": "residual-normal", "minibatch": 8000, "threads": 2,
     "epoch_s": null, "blas": "OpenBLAS 0.3.21"}])");
  const std::vector<LearnerRow> rows = read_torch_rows(p);
  ASSERT_EQ(rows.size(), 2u);
  EXPECT_EQ(rows[0].algo, "ddpg");
  EXPECT_EQ(rows[0].updates_per_s, 329.0);
  EXPECT_EQ(rows[1].impl, "pytorch");  // the default
  EXPECT_EQ(rows[1].network, "residual-normal");
  EXPECT_EQ(rows[1].epoch_s, 0.0);  // null: not measured
  EXPECT_EQ(rows[0].windows, (std::vector<double>{320, 329, 331}));
  EXPECT_EQ(rows[0].blas, "OpenBLAS 0.3.21 core=Haswell");
  EXPECT_EQ(rows[1].threads, 2);
}

TEST_F(LearnerRows, RefusesPyTorchRowsWithoutOpenBlas) {
  const std::string mkl = write("mkl.json", R"([{"impl": "pytorch", "algo": "ddpg",
    "network": "mlp400-300", "minibatch": 64, "threads": 1, "updates_per_s": 1.0,
    "blas": "NOT OpenBLAS: /usr/lib/libmkl_rt.so"}])");
  EXPECT_NE(error_of(mkl).find(mkl + ": learner row 0: PyTorch's BLAS is 'NOT OpenBLAS: "
                                     "/usr/lib/libmkl_rt.so', not OpenBLAS"),
            std::string::npos)
      << error_of(mkl);
  const std::string none = write("noblas.json", R"([{"impl": "pytorch", "algo": "ppo",
    "network": "residual", "minibatch": 8000, "threads": 1, "epoch_s": 0.1}])");
  EXPECT_NE(error_of(none).find("PyTorch's BLAS is not recorded"), std::string::npos)
      << error_of(none);
  // batchnav's own rows need no BLAS record.
  EXPECT_EQ(error_of(write("ours.json", R"([{"impl": "batchnav", "algo": "ppo",
    "network": "residual", "minibatch": 8000, "threads": 1, "epoch_s": 0.1}])")),
            "");
}

TEST_F(LearnerRows, BadFilesNameThemselves) {
  const std::string none = (dir / "none.json").string();
  EXPECT_EQ(error_of(none), none + ": cannot open the learner rows");
  const std::string broken = write("broken.json", "[{\"algo\": ");
  EXPECT_EQ(error_of(broken).rfind(broken + ": not JSON: ", 0), 0u) << error_of(broken);
  const std::string object = write("object.json", "{\"rows\": []}");
  EXPECT_EQ(error_of(object).rfind(object + ": expected an array", 0), 0u);
  const std::string row = write("row.json", R"([{"algo": "sgemm"}, {"algo": "ddpg", "minibatch": 1,
    "threads": 1}])");
  EXPECT_EQ(error_of(row).rfind(row + ": learner row 1: ", 0), 0u) << error_of(row);
  EXPECT_NE(error_of(row).find("network"), std::string::npos) << error_of(row);
}

}  // namespace
