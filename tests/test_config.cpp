// core/config.hpp and envs/settings.hpp: the key tree, YAML files, overrides, and the error
// messages for every kind of bad input.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>

#include "core/config.hpp"
#include "envs/settings.hpp"
#include "envs/worlds.hpp"
#include "test_helpers.hpp"

using namespace batchnav;
namespace fs = std::filesystem;

namespace {

using tst::TempDir;

// Runs f, expects a ConfigError, returns its message.
template <class F>
std::string config_error(F&& f) {
  try {
    f();
  } catch (const ConfigError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "expected ConfigError, got another exception: " << e.what();
    return "";
  }
  ADD_FAILURE() << "expected ConfigError, nothing was thrown";
  return "";
}

#define EXPECT_CONTAINS(msg, part)                          \
  EXPECT_NE(std::string(msg).find(part), std::string::npos) \
      << "message: \"" << (msg) << "\" lacks \"" << (part) << "\""

}  // namespace

// --------------------------------------------------------------------------------------------
// ConfigSchema on its own.

TEST(ConfigSchema, SetsEachTypeAndChecksRanges) {
  float f = 1.0f;
  int i = 2;
  int64_t l = 3;
  bool b = false;
  std::string s = "a";
  ConfigSchema c;
  c.add("grp.f", &f, -1.0, 10.0, "a float");
  c.add("grp.i", &i, 0, 5, "an int");
  c.add("l", &l, 0, INT64_MAX, "an int64");
  c.add("grp.b", &b, "a bool");
  c.add("s", &s, {"a", "bb"}, "a string");
  ASSERT_NE(c.find("grp.f"), nullptr);
  EXPECT_EQ(c.find("nope"), nullptr);
  EXPECT_EQ(c.keys().size(), 5u);

  c.set("grp.f", "2.5", "test");
  EXPECT_FLOAT_EQ(f, 2.5f);
  c.set("grp.f", "-1", "test");  // inclusive bounds
  EXPECT_FLOAT_EQ(f, -1.0f);
  c.set("grp.f", "1e1", "test");
  EXPECT_FLOAT_EQ(f, 10.0f);
  c.set("grp.i", "5", "test");
  EXPECT_EQ(i, 5);
  c.set("grp.i", "+0", "test");
  EXPECT_EQ(i, 0);
  c.set("l", "9000000000", "test");
  EXPECT_EQ(l, 9000000000LL);
  for (const char* t : {"true", "1", "yes", "on", "TRUE"}) {
    b = false;
    c.set("grp.b", t, "test");
    EXPECT_TRUE(b) << t;
  }
  for (const char* t : {"false", "0", "no", "off", "Off"}) {
    b = true;
    c.set("grp.b", t, "test");
    EXPECT_FALSE(b) << t;
  }
  c.set("s", "bb", "test");
  EXPECT_EQ(s, "bb");
  c.set_override("grp.f=3.25");
  EXPECT_FLOAT_EQ(f, 3.25f);

  // Rejections leave the value alone.
  const float before = f;
  for (const char* v : {"10.5", "-2", "abc", "", "1.0x", "nan", "inf"}) {
    const std::string m = config_error([&] { c.set("grp.f", v, "where"); });
    EXPECT_CONTAINS(m, "grp.f");
    EXPECT_CONTAINS(m, "where");
    EXPECT_CONTAINS(m, "[-1, 10]");
  }
  EXPECT_EQ(f, before);
  for (const char* v : {"6", "-1", "2.5", "x", ""}) config_error([&] { c.set("grp.i", v, "w"); });
  EXPECT_EQ(i, 0);
  for (const char* v : {"maybe", "2", ""}) config_error([&] { c.set("grp.b", v, "w"); });
  const std::string ms = config_error([&] { c.set("s", "c", "w"); });
  EXPECT_CONTAINS(ms, "one of a bb");
  EXPECT_EQ(s, "bb");
}

TEST(ConfigSchema, UnknownKeySuggestsNearest) {
  float noise = 0;
  int rays = 1;
  ConfigSchema c;
  c.add("sensor.noise", &noise, 0, 1, "");
  c.add("sensor.n_rays", &rays, 1, 10, "");
  const std::string m = config_error([&] { c.set("sensor.nosie", "0.1", "command line"); });
  EXPECT_CONTAINS(m, "unknown config key 'sensor.nosie'");
  EXPECT_CONTAINS(m, "did you mean 'sensor.noise'");
  EXPECT_CONTAINS(m, "command line");
  // Nothing close: no suggestion.
  const std::string far = config_error([&] { c.set("completely.different", "1", "x"); });
  EXPECT_CONTAINS(far, "unknown config key");
  EXPECT_EQ(far.find("did you mean"), std::string::npos) << far;
  // A name from elsewhere for a map file points at ours.
  std::string file;
  c.add("map.file", &file, {}, "");
  const std::string map = config_error([&] { c.set("world.map", "office.yaml", "x"); });
  EXPECT_CONTAINS(map, "unknown config key 'world.map' (did you mean 'map.file'?)");
}

TEST(ConfigSchema, MalformedOverrides) {
  float f = 0;
  ConfigSchema c;
  c.add("a.b", &f, 0, 1, "");
  for (const char* bad : {"a.b", "=1", "", "a.b 0.5"}) {
    const std::string m = config_error([&] { c.set_override(bad); });
    EXPECT_CONTAINS(m, "key=value");
    EXPECT_CONTAINS(m, std::string("'") + bad + "'");
  }
  // An empty value is a bad value, not a malformed assignment.
  const std::string m = config_error([&] { c.set_override("a.b="); });
  EXPECT_CONTAINS(m, "a.b");
  // The value may contain '='.
  std::string s;
  c.add("t", &s, {}, "");
  c.set_override("t=x=y");
  EXPECT_EQ(s, "x=y");
}

TEST(ConfigSchema, YamlToYamlRoundTrip) {
  TempDir dir;
  Settings a;
  find_world("robotis_stage3")->apply(a);
  a.world = "robotis_stage3";
  a.sensor.noise_sigma = 0.0125f;
  a.max_steps = 321;
  a.reward_exclusive = false;
  a.seed = 123456789012LL;
  a.target_reject = "none";
  const std::string text = bind_settings(a).to_yaml(true);
  const std::string path = dir.write("dump.yaml", text);
  Settings b;
  bind_settings(b).load_yaml_file(path);
  const ConfigSchema sa = bind_settings(a), sb = bind_settings(b);
  ASSERT_EQ(sa.keys().size(), sb.keys().size());
  for (size_t k = 0; k < sa.keys().size(); ++k)
    EXPECT_EQ(sa.value_text(sa.keys()[k]), sb.value_text(sb.keys()[k])) << sa.keys()[k].name;
  EXPECT_EQ(b.max_steps, 321);
  EXPECT_FLOAT_EQ(b.sensor.noise_sigma, 0.0125f);
  EXPECT_FALSE(b.reward_exclusive);
  EXPECT_EQ(b.seed, 123456789012LL);
}

// --------------------------------------------------------------------------------------------
// resolve_settings: precedence and errors.

TEST(ResolveSettings, PresetThenFileThenOverrides) {
  TempDir dir;
  const Settings d = resolve_settings("", "", {});
  EXPECT_EQ(d.world, "tb3_8x8_simple");
  EXPECT_EQ(d.max_steps, 800);
  EXPECT_FLOAT_EQ(d.sensor.noise_sigma, 0.01f);

  const Settings p = resolve_settings("tb3_4x4_simple", "", {});
  EXPECT_EQ(p.world, "tb3_4x4_simple");
  EXPECT_FLOAT_EQ(p.sensor.no_return, 1.8f);
  EXPECT_FLOAT_EQ(p.range_norm, 1.8f);
  EXPECT_FLOAT_EQ(p.distance_norm, 2.828f);
  EXPECT_FLOAT_EQ(p.arrival_radius, 0.15f);

  const std::string y = dir.write("run.yaml",
                                  "world: robotis_stage2\n"
                                  "sensor:\n"
                                  "  noise: 0.02\n"
                                  "  n_rays: 30\n"
                                  "  pool: 3\n"
                                  "env:\n"
                                  "  max_steps: 500\n"
                                  "reward.arrive: 200\n");
  // --world (the argument) beats the file's world, but the file's other keys still apply.
  const Settings a = resolve_settings("tb3_4x4_simple", y, {});
  EXPECT_EQ(a.world, "tb3_4x4_simple");
  EXPECT_FLOAT_EQ(a.collision_range, 0.2f);  // tb3 preset
  EXPECT_FLOAT_EQ(a.sensor.noise_sigma, 0.02f);
  // Without the argument the file names the world; the file beats the preset.
  const Settings f = resolve_settings("", y, {});
  EXPECT_EQ(f.world, "robotis_stage2");
  EXPECT_FLOAT_EQ(f.collision_range, 0.13f);  // robotis preset
  EXPECT_FLOAT_EQ(f.sensor.noise_sigma, 0.02f);
  EXPECT_EQ(f.sensor.n_rays, 30);
  EXPECT_EQ(f.sensor.pool, 3);
  EXPECT_EQ(f.max_steps, 500);
  EXPECT_FLOAT_EQ(f.reward.arrive, 200.0f);
  // Overrides beat the file, and world= in the overrides beats the file's world...
  const Settings o = resolve_settings("", y, {"env.max_steps=7", "world=tb3_8x8_complex"});
  EXPECT_EQ(o.world, "tb3_8x8_complex");
  EXPECT_EQ(o.max_steps, 7);
  EXPECT_FLOAT_EQ(o.sensor.noise_sigma, 0.02f);  // still from the file
  EXPECT_FLOAT_EQ(o.collision_range, 0.2f);      // the nav8 preset, not robotis
  // ... and must agree with the argument when both are given.
  EXPECT_THROW(resolve_settings("tb3_4x4_simple", y, {"world=tb3_8x8_complex"}), ConfigError);
  EXPECT_EQ(resolve_settings("tb3_4x4_simple", "", {"world=tb3_4x4_simple"}).world,
            "tb3_4x4_simple");
  // A file value beats the preset value of the world it names.
  const std::string y2 = dir.write("b.yaml", "world: tb3_4x4_simple\nsensor:\n  no_return: 2.5\n");
  EXPECT_FLOAT_EQ(resolve_settings("", y2, {}).sensor.no_return, 2.5f);
}

TEST(ResolveSettings, YamlLookup) {
  TempDir dir;
  const std::string y =
      dir.write("l.yaml", "world: tb3_4x4_complex\nsensor:\n  noise: 0.5\nobs.layout: dra14\n");
  std::string v;
  ASSERT_TRUE(yaml_file_lookup(y, "world", v));
  EXPECT_EQ(v, "tb3_4x4_complex");
  ASSERT_TRUE(yaml_file_lookup(y, "sensor.noise", v));
  EXPECT_EQ(v, "0.5");
  ASSERT_TRUE(yaml_file_lookup(y, "obs.layout", v));
  EXPECT_EQ(v, "dra14");
  EXPECT_FALSE(yaml_file_lookup(y, "sensor.n_rays", v));
  EXPECT_FALSE(yaml_file_lookup(y, "run", v));
}

TEST(ResolveSettings, UnknownWorld) {
  for (const auto& call :
       {std::function<void()>([] { resolve_settings("tb3_9x9", "", {}); }),
        std::function<void()>([] { resolve_settings("", "", {"world=tb3_9x9"}); })}) {
    const std::string m = config_error(call);
    EXPECT_CONTAINS(m, "tb3_9x9");
    EXPECT_CONTAINS(m, "tb3_8x8_simple");  // lists the known worlds
    EXPECT_CONTAINS(m, "robotis_stage4");
  }
  Settings s;
  s.world = "nowhere";
  EXPECT_CONTAINS(config_error([&] { build_world(s); }), "nowhere");
  EXPECT_EQ(find_world("nowhere"), nullptr);
}

TEST(ResolveSettings, UnknownKeyWithDidYouMean) {
  const std::string m =
      config_error([] { resolve_settings("tb3_8x8_simple", "", {"sensor.nosie=0.1"}); });
  EXPECT_CONTAINS(m, "sensor.nosie");
  EXPECT_CONTAINS(m, "did you mean 'sensor.noise'");
  const std::string m2 = config_error([] { resolve_settings("", "", {"env.max_step=3"}); });
  EXPECT_CONTAINS(m2, "did you mean 'env.max_steps'");
}

TEST(ResolveSettings, OutOfRangeNamesKeyValueAndRange) {
  const std::string m = config_error([] { resolve_settings("", "", {"sensor.noise=20"}); });
  EXPECT_CONTAINS(m, "sensor.noise");
  EXPECT_CONTAINS(m, "'20'");
  EXPECT_CONTAINS(m, "[0, 10]");
  const std::string m2 = config_error([] { resolve_settings("", "", {"env.max_steps=0"}); });
  EXPECT_CONTAINS(m2, "env.max_steps");
  EXPECT_CONTAINS(m2, "'0'");
  EXPECT_CONTAINS(m2, "[1, ");
  const std::string m3 = config_error([] { resolve_settings("", "", {"robot.drive=tracks"}); });
  EXPECT_CONTAINS(m3, "robot.drive");
  EXPECT_CONTAINS(m3, "tracks");
  EXPECT_CONTAINS(m3, "unicycle");
  const std::string m4 = config_error([] { resolve_settings("", "", {"run.n_envs=2.5"}); });
  EXPECT_CONTAINS(m4, "run.n_envs");
  EXPECT_CONTAINS(m4, "2.5");
}

TEST(ResolveSettings, MalformedAssignment) {
  const std::string m = config_error([] { resolve_settings("", "", {"sensor.noise"}); });
  EXPECT_CONTAINS(m, "key=value");
  EXPECT_CONTAINS(m, "sensor.noise");
}

TEST(ResolveSettings, CrossKeyConstraints) {
  const std::string m = config_error([] { resolve_settings("", "", {"sensor.pool=3"}); });
  EXPECT_CONTAINS(m, "sensor.pool");
  config_error([] { resolve_settings("", "", {"sensor.range_min=4", "sensor.range_max=3"}); });
  config_error([] { resolve_settings("", "", {"target.x_min=1", "target.x_max=0"}); });
  config_error([] { resolve_settings("", "", {"target.y_min=1", "target.y_max=0"}); });
  EXPECT_NO_THROW(resolve_settings("", "", {"sensor.n_rays=30", "sensor.pool=3"}));
}

TEST(ResolveSettings, YamlBadKeyNamesFileAndLine) {
  TempDir dir;
  const std::string y = dir.write("bad.yaml",
                                  "world: tb3_4x4_simple\n"
                                  "sensor:\n"
                                  "  n_rays: 10\n"
                                  "  nosie: 0.1\n");
  const std::string m = config_error([&] { resolve_settings("", y, {}); });
  EXPECT_CONTAINS(m, y + ":4");
  EXPECT_CONTAINS(m, "sensor.nosie");
  EXPECT_CONTAINS(m, "did you mean 'sensor.noise'");
  // A bad value in a file names the file and line too.
  const std::string y2 = dir.write("range.yaml", "env:\n  max_steps: -4\n");
  const std::string m2 = config_error([&] { resolve_settings("", y2, {}); });
  EXPECT_CONTAINS(m2, y2 + ":2");
  EXPECT_CONTAINS(m2, "env.max_steps");
  EXPECT_CONTAINS(m2, "-4");
  // A list where a value belongs.
  const std::string y3 = dir.write("list.yaml", "sensor:\n  noise: [1, 2]\n");
  const std::string m3 = config_error([&] { resolve_settings("", y3, {}); });
  EXPECT_CONTAINS(m3, y3 + ":2");
  EXPECT_CONTAINS(m3, "sensor.noise");
}

// A key given twice is an error naming both lines, never the last one winning: the same name
// twice in one map, a map given twice, and a nested key beside its dotted spelling.
TEST(ResolveSettings, YamlDuplicateKeysNameBothLines) {
  TempDir dir;
  const std::string y1 = dir.write("twice.yaml", "reward:\n  arrive: 100\n  arrive: 7\n");
  const std::string m1 = config_error([&] { resolve_settings("", y1, {}); });
  EXPECT_CONTAINS(m1, y1 + ":3: key 'reward.arrive' is given twice (also at line 2)");
  const std::string y2 = dir.write("maps.yaml", "run:\n  n_envs: 3\nrun:\n  seed: 2\n");
  EXPECT_CONTAINS(config_error([&] { resolve_settings("", y2, {}); }),
                  y2 + ":3: key 'run' is given twice (also at line 1)");
  const std::string y3 =
      dir.write("dotted.yaml", "reward:\n  arrive: 100\n  collision: -10\nreward.arrive: 5\n");
  EXPECT_CONTAINS(config_error([&] { resolve_settings("", y3, {}); }),
                  y3 + ":4: key 'reward.arrive' is given twice (also at line 2)");
  // The lines are the keys' lines, also where a value is on the next line.
  const std::string y4 =
      dir.write("nextline.yaml", "reward:\n  arrive:\n    100\nreward.arrive:\n  5\n");
  EXPECT_CONTAINS(config_error([&] { resolve_settings("", y4, {}); }),
                  y4 + ":4: key 'reward.arrive' is given twice (also at line 2)");
  // Different keys under one map given once each are fine.
  const std::string ok = dir.write("ok.yaml", "reward:\n  arrive: 100\nreward.collision: -3\n");
  const Settings s = resolve_settings("", ok, {});
  EXPECT_FLOAT_EQ(s.reward.arrive, 100.0f);
  EXPECT_FLOAT_EQ(s.reward.collision, -3.0f);
}

TEST(ResolveSettings, UnreadableYamlFile) {
  TempDir dir;
  const std::string missing = dir.file("does_not_exist.yaml");
  const std::string m = config_error([&] { resolve_settings("", missing, {}); });
  EXPECT_CONTAINS(m, missing);
  EXPECT_CONTAINS(m, "cannot open");
}

TEST(ResolveSettings, YamlSyntaxError) {
  TempDir dir;
  const std::string y = dir.write(
      "syntax.yaml", "world: tb3_4x4_simple\nsensor: {noise: 0.1\nenv:\n  max_steps: 3\n");
  const std::string m = config_error([&] { resolve_settings("", y, {}); });
  EXPECT_CONTAINS(m, y + ":");
  EXPECT_CONTAINS(m, "YAML syntax error");
  const std::string y2 = dir.write("tabs.yaml", "sensor:\n  noise: 0.1\n bad_indent: 2\n");
  const std::string m2 = config_error([&] { resolve_settings("", y2, {}); });
  EXPECT_CONTAINS(m2, y2 + ":");
  // A top level that is not a map.
  const std::string y3 = dir.write("scalar.yaml", "just a string\n");
  EXPECT_CONTAINS(config_error([&] { resolve_settings("", y3, {}); }), y3);
  // An empty file is fine (nothing to apply).
  const std::string y4 = dir.write("empty.yaml", "");
  EXPECT_NO_THROW(resolve_settings("tb3_4x4_simple", y4, {}));
}

TEST(ResolveSettings, EveryPresetResolvesAndEveryKeyRoundTrips) {
  for (const std::string& name : world_names()) {
    Settings s = resolve_settings(name, "", {});
    EXPECT_EQ(s.world, name);
    // Each key accepts its own printed value.
    const ConfigSchema c = bind_settings(s);
    for (const ConfigKey& k : c.keys())
      EXPECT_NO_THROW(c.set(k.name, c.value_text(k), "self")) << name << " " << k.name;
  }
}
