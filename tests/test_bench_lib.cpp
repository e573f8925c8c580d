// bench/bench_lib: the JSON of `batchnav bench --json`, parsed back: every string escaped (quotes,
// backslashes, control characters, bytes that are not UTF-8), figures that are not finite
// written as null, the fields tests/check_bench_json.py and scripts/bench_markdown.py read.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <nlohmann/json.hpp>

#include "bench/bench_lib.hpp"

namespace {

using namespace batchnav;
using nlohmann::json;

TEST(BenchJson, StringsEscapedAndFiguresThatAreNotFiniteNull) {
  BenchRow a;
  a.c = {"a \"quoted\" \\ world\n\t", 30, 64, 2, "off"};
  a.colliders = 7;
  a.tree = true;
  a.steps_per_s = 1.5e6;
  a.box2d_steps_per_s = 3e4;
  a.one_thread_steps_per_s = 1e6;
  a.one_thread_per_cpu = {{0, 0.9e6}, {1, 1.1e6}};
  a.seconds = 0.25;
  BenchRow b;
  b.c = {"tb3_8x8_simple", 10, 4096, 1};
  b.mode = "env+training";
  b.preset = "p\\\"x";
  b.steps_per_s = std::numeric_limits<double>::quiet_NaN();
  b.box2d_steps_per_s = std::numeric_limits<double>::infinity();
  b.one_thread_per_cpu = {{3, -std::numeric_limits<double>::infinity()}};
  const std::string machine = "CPU \"x\" \\ \x01 \xff";
  const json learners = json::array({{{"impl", "batchnav"}, {"algo", "ddpg"}}});
  const json d = json::parse(bench_json({a, b}, machine, learners));
  EXPECT_EQ(d["machine"], "CPU \"x\" \\ \x01 \xef\xbf\xbd");  // the stray byte replaced
  ASSERT_EQ(d["rows"].size(), 2u);
  const json& r = d["rows"][0];
  EXPECT_EQ(r["world"], a.c.world);
  EXPECT_EQ(r["n_rays"], 30);
  EXPECT_EQ(r["n_envs"], 64);
  EXPECT_EQ(r["threads"], 2);
  EXPECT_EQ(r["mode"], "env");
  EXPECT_EQ(r["colliders"], 7);
  EXPECT_EQ(r["broadphase"], true);
  EXPECT_EQ(r["steps_per_s"], 1.5e6);
  EXPECT_EQ(r["box2d_steps_per_s"], 3e4);
  EXPECT_DOUBLE_EQ(r["speedup_vs_box2d"].get<double>(), 50.0);
  EXPECT_EQ(r["one_thread_steps_per_s"], 1e6);
  EXPECT_DOUBLE_EQ(r["speedup_vs_1_thread"].get<double>(), 1.5);
  EXPECT_EQ(r["one_thread_per_cpu"], json::parse(R"([{"cpu": 0, "steps_per_s": 900000.0},
                                                     {"cpu": 1, "steps_per_s": 1100000.0}])"));
  EXPECT_EQ(r["seconds"], 0.25);
  EXPECT_FALSE(r.contains("preset"));
  const json& s = d["rows"][1];
  EXPECT_EQ(s["preset"], b.preset);
  EXPECT_EQ(s["mode"], "env+training");
  EXPECT_TRUE(s["steps_per_s"].is_null());
  EXPECT_TRUE(s["box2d_steps_per_s"].is_null());
  EXPECT_TRUE(s["speedup_vs_box2d"].is_null());  // NaN / inf
  EXPECT_EQ(s["one_thread_steps_per_s"], 0.0);
  EXPECT_EQ(s["speedup_vs_1_thread"], 0.0);  // none measured
  EXPECT_TRUE(s["one_thread_per_cpu"][0]["steps_per_s"].is_null());
  EXPECT_EQ(d["learner_rows"], learners);
}

TEST(BenchJson, NoRows) {
  const json d = json::parse(bench_json({}, "m", json::array()));
  EXPECT_EQ(d, json::parse(R"({"machine": "m", "rows": [], "learner_rows": []})"));
  EXPECT_TRUE(finite_or_null(std::nan("")).is_null());
  EXPECT_EQ(finite_or_null(2.5), 2.5);
}

}  // namespace
