#include "learners/sweep/spec.hpp"

#include <yaml-cpp/yaml.h>

#include <boost/random/sobol.hpp>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <random>
#include <set>
#include <sstream>

#include "learners/safetensors.hpp"

namespace batchnav {

namespace fs = std::filesystem;

namespace {

// Keys a trial's config gets from the sweep itself.
const std::map<std::string, std::string> kReserved = {
    {"train.steps", "the sweep's `budget`"},
    {"run.seed", "the sweep's `seeds`"},
    {"run.threads", "--threads-per-run"},
};

bool reserved(const std::string& key, std::string& why) {
  auto it = kReserved.find(key);
  if (it == kReserved.end()) return false;
  why = it->second;
  return true;
}

class Reader {
 public:
  explicit Reader(std::string path) : path_(std::move(path)) {}
  [[noreturn]] void fail(const YAML::Node& n, const std::string& what) const {
    const int line = n.IsDefined() ? n.Mark().line + 1 : 0;
    throw SpecError(path_ + (line > 0 ? ":" + std::to_string(line) : "") + ": " + what);
  }
  [[noreturn]] void fail(int line, const std::string& what) const {
    throw SpecError(path_ + (line > 0 ? ":" + std::to_string(line) : "") + ": " + what);
  }
  std::string scalar(const YAML::Node& n, const std::string& key) const {
    if (!n.IsScalar()) fail(n, key + ": expected a single value");
    return n.Scalar();
  }
  double number(const YAML::Node& n, const std::string& key) const {
    const std::string s = scalar(n, key);
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (s.empty() || *end != '\0' || !std::isfinite(v))
      fail(n, key + ": '" + s + "' is not a finite number");
    return v;
  }
  int64_t integer(const YAML::Node& n, const std::string& key, int64_t lo, int64_t hi) const {
    const std::string s = scalar(n, key);
    char* end = nullptr;
    errno = 0;
    const long long v = std::strtoll(s.c_str(), &end, 10);
    if (s.empty() || *end != '\0' || errno == ERANGE)
      fail(n, key + ": '" + s + "' is not an integer");
    if (v < lo || v > hi)
      fail(n, key + ": " + s + " is out of range [" + std::to_string(lo) + ", " +
                  std::to_string(hi) + "]");
    return v;
  }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
};

std::string fmt_value(double v, bool integer) {
  if (integer) return std::to_string((long long)std::llround(v));
  char b[64];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

bool looks_numeric(const std::string& s) {
  if (s.empty()) return false;
  char* end = nullptr;
  const double v = std::strtod(s.c_str(), &end);
  return *end == '\0' && std::isfinite(v);
}

// A value at u in [0, 1) of a range, or of a list's entries (uniformly).
std::string draw(const SweepParam& p, double u) {
  if (!p.range) {
    const size_t i = std::min(p.values.size() - 1, size_t(u * double(p.values.size())));
    return p.values[i];
  }
  double v = p.log ? std::exp(std::log(p.min) + u * (std::log(p.max) - std::log(p.min)))
                   : p.min + u * (p.max - p.min);
  return fmt_value(v, p.integer);
}

// The values of a grid axis: the list, or num values from min to max (geometric with log).
std::vector<std::string> axis(const SweepParam& p) {
  if (!p.range) return p.values;
  std::vector<std::string> out;
  for (int i = 0; i < p.num; ++i) {
    const double t = double(i) / double(p.num - 1);
    const double v = p.log ? std::exp(std::log(p.min) + t * (std::log(p.max) - std::log(p.min)))
                           : p.min + t * (p.max - p.min);
    out.push_back(fmt_value(v, p.integer));
  }
  return out;
}

// Everything but the points: what --extend keeps. The base is its resolved config (the text of
// every key), so that an edited base file is a changed spec and the same spec run from another
// folder is not.
std::string canonical_frame(const SweepSpec& s) {
  std::ostringstream o;
  RunConfig base =
      resolve_run_config(s.base_is_file ? "" : s.base, s.base_is_file ? s.base : "", {});
  o << "base=" << sha256_hex(bind_run_config(base).to_yaml()) << "\n";
  for (const auto& a : s.set) o << "set " << a << "\n";
  o << "budget=" << s.budget << "\nseeds=";
  for (auto x : s.seeds) o << x << ",";
  o << "\nparams=";
  for (const auto& p : s.params) o << p.key << ",";
  o << "\nmetric=" << s.metric << (s.maximize ? " max" : " min") << " tiebreak=" << s.tiebreak
    << (s.tiebreak_maximize ? " max" : " min") << "\n";
  if (s.halving)
    o << "halving eta=" << s.eta << " min_budget=" << s.min_budget << (s.async ? " async" : "")
      << "\n";
  return o.str();
}

std::string canonical(const SweepSpec& s) {
  std::ostringstream o;
  o << canonical_frame(s);
  o << "search=" << s.search << " n=" << s.n << " search_seed=" << s.search_seed << "\n";
  for (const auto& p : s.params) {
    o << "param " << p.key;
    if (p.range)
      o << " range " << fmt_value(p.min, false) << " " << fmt_value(p.max, false) << " log "
        << p.log << " num " << p.num;
    else
      for (const auto& v : p.values) o << " [" << v << "]";
    o << "\n";
  }
  return o.str();
}

void read_metric(const Reader& r, const YAML::Node& n, const std::string& key, std::string& name,
                 bool& maximize) {
  if (n.IsMap()) {
    for (const auto& kv : n) {
      const std::string k = kv.first.as<std::string>();
      if (k != "name" && k != "goal")
        r.fail(kv.first, key + "." + k + ": unknown key (name, goal)");
    }
    if (!n["name"]) r.fail(n, key + ": needs name:");
    name = r.scalar(n["name"], key + ".name");
    if (n["goal"]) {
      const std::string g = r.scalar(n["goal"], key + ".goal");
      if (g != "max" && g != "min") r.fail(n["goal"], key + ".goal: '" + g + "' is not max or min");
      maximize = g == "max";
    }
  } else {
    name = r.scalar(n, key);
  }
  if (name.rfind("eval.", 0) != 0 && name.rfind("updates.", 0) != 0)
    r.fail(n, key + ": '" + name + "' is neither eval.<field> nor updates.<column>");
  const Fields known =
      name.rfind("eval.", 0) == 0 ? eval_fields(EvalResult{}) : update_fields(UpdateRow{});
  std::string names;
  for (const auto& f : known) {
    if (f.first == name) return;
    names += " " + f.first;
  }
  r.fail(n, key + ": unknown metric '" + name + "'; known:" + names);
}

}  // namespace

Fields eval_fields(const EvalResult& r) {
  return {{"eval.success_rate", r.success_rate},
          {"eval.collision_rate", r.collision_rate},
          {"eval.timeout_rate", r.timeout_rate},
          {"eval.impassable_rate", r.impassable_rate},
          {"eval.mean_targets_collected", r.mean_targets_collected},
          {"eval.mean_path_length_m", r.mean_path_length_m},
          {"eval.mean_steps", r.mean_steps},
          {"eval.mean_time_to_target_s", r.mean_time_to_target_s},
          {"eval.mean_steps_all", r.mean_steps_all},
          {"eval.episodes", double(r.episodes)},
          {"eval.targets_per_episode", double(r.targets_per_episode)},
          {"eval.arrival_radius_m", r.arrival_radius_m}};
}

Fields update_fields(const UpdateRow& r) {
  return {{"updates.success_rate", r.success_rate},
          {"updates.collision_rate", r.collision_rate},
          {"updates.avg_reward_per_step", r.avg_reward_per_step},
          {"updates.policy_loss", r.policy_loss},
          {"updates.value_loss", r.value_loss},
          {"updates.entropy", r.entropy},
          {"updates.noise_scale", r.noise_scale},
          {"updates.episodes", double(r.episodes)}};  // (no wall-clock rates: not reproducible)
}

bool is_eval_metric(const std::string& name) {
  return name.rfind("eval.", 0) == 0;
}

std::string SweepPoint::json() const {
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  for (const auto& [k, v] : values) {
    if (!looks_numeric(v)) {
      j[k] = v;
      continue;
    }
    auto n = nlohmann::ordered_json::parse(v, nullptr, false);  // 120 stays an integer
    j[k] = n.is_discarded() ? nlohmann::ordered_json(std::strtod(v.c_str(), nullptr)) : n;
  }
  return j.dump();
}

std::string SweepPoint::label() const {
  std::string s;
  for (const auto& [k, v] : values) s += (s.empty() ? "" : " ") + k + "=" + v;
  return s.empty() ? "(base)" : s;
}

std::vector<int64_t> SweepSpec::rung_budgets() const {
  if (!halving) return {budget};
  const int K =
      int(std::floor(std::log(double(budget) / double(min_budget)) / std::log(eta) + 1e-9));
  std::vector<int64_t> out;
  for (int k = K; k >= 0; --k) {
    const int64_t b = std::max<int64_t>(1, std::llround(double(budget) / std::pow(eta, k)));
    if (out.empty() || b > out.back()) out.push_back(b);
  }
  return out;
}

bool SweepSpec::needs_eval() const {
  return is_eval_metric(metric) || (!tiebreak.empty() && is_eval_metric(tiebreak));
}

SweepSpec load_sweep_spec(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) throw SpecError(path + ": cannot read the sweep spec");
  std::stringstream ss;
  ss << f.rdbuf();
  return parse_sweep_spec(ss.str(), path);
}

SweepSpec parse_sweep_spec(const std::string& text, const std::string& path) {
  const Reader r(path);
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw SpecError(path + ":" + std::to_string(e.mark.line + 1) + ": not valid YAML: " + e.msg);
  }
  if (!root.IsMap()) throw SpecError(path + ": a sweep spec is a YAML map (base:, budget:, ...)");
  SweepSpec s;
  s.path = path;
  s.text = text;
  static const std::set<std::string> kTop = {"base",   "set",      "budget",      "seeds",
                                             "search", "n",        "search_seed", "params",
                                             "metric", "tiebreak", "halving"};
  std::set<std::string> seen;
  for (const auto& kv : root) {
    const std::string k = kv.first.as<std::string>();
    if (!kTop.count(k))
      r.fail(kv.first, "unknown key '" + k +
                           "' (known: base, set, budget, seeds, search, n, search_seed, params, "
                           "metric, tiebreak, halving)");
    if (!seen.insert(k).second) r.fail(kv.first, "'" + k + "' is given twice");
  }
  for (const char* k : {"base", "budget", "metric"})
    if (!root[k]) throw SpecError(path + ": missing key '" + std::string(k) + "'");

  // base: a training preset, or a config file (relative to the spec's folder).
  s.base = r.scalar(root["base"], "base");
  if (!find_train_preset(s.base)) {
    fs::path p(s.base);
    if (p.is_relative()) p = fs::path(path).parent_path() / p;
    std::error_code ec;
    if (!fs::is_regular_file(p, ec)) {
      std::string names;
      for (const auto& q : train_presets()) names += " " + q.name;
      r.fail(root["base"],
             "base: '" + s.base +
                 "' is neither a training preset nor a config file; presets:" + names);
    }
    s.base = p.lexically_normal().string();
    s.base_is_file = true;
  }

  RunConfig probe;
  const ConfigSchema schema = bind_run_config(probe);
  auto check_key = [&](const YAML::Node& at, const std::string& key) -> const ConfigKey* {
    std::string why;
    if (reserved(key, why)) r.fail(at, key + ": set by the sweep (" + why + "), not a key to give");
    if (key == "world") return nullptr;
    const ConfigKey* k = schema.find(key);
    if (!k) r.fail(at, "unknown config key '" + key + "' (`batchnav config` lists them)");
    return k;
  };

  // A value the key rejects, with the line it is on (the whole config of each point is checked
  // again by trial_config).
  auto check_value = [&](const YAML::Node& at, const std::string& key, const std::string& v) {
    if (key == "world") return;
    try {
      schema.set(key, v, path + ":" + std::to_string(at.Mark().line + 1));
    } catch (const ConfigError& e) {
      throw SpecError(e.what());
    }
  };
  if (const YAML::Node set = root["set"]) {
    if (!set.IsMap()) r.fail(set, "set: expected a map of key: value");
    for (const auto& kv : set) {
      const std::string k = kv.first.as<std::string>();
      check_key(kv.first, k);
      const std::string v = r.scalar(kv.second, "set." + k);
      check_value(kv.second, k, v);
      s.set.push_back(k + "=" + v);
    }
  }
  s.budget = r.integer(root["budget"], "budget", 1, int64_t(1) << 50);
  if (const YAML::Node seeds = root["seeds"]) {
    if (seeds.IsSequence()) {
      std::set<int64_t> uniq;
      for (const auto& x : seeds) {
        const int64_t v = r.integer(x, "seeds", 0, int64_t(1) << 62);
        if (!uniq.insert(v).second) r.fail(x, "seeds: " + std::to_string(v) + " is listed twice");
        s.seeds.push_back(v);
      }
      if (s.seeds.empty()) r.fail(seeds, "seeds: the list is empty");
    } else {  // a count: seeds 1 .. n
      const int64_t n = r.integer(seeds, "seeds", 1, 10000);
      for (int64_t i = 1; i <= n; ++i) s.seeds.push_back(i);
    }
  } else {
    s.seeds = {1};
  }
  if (const YAML::Node n = root["search"]) {
    s.search = r.scalar(n, "search");
    if (s.search != "grid" && s.search != "random" && s.search != "sobol")
      r.fail(n, "search: '" + s.search + "' is not grid, random or sobol");
  }
  if (const YAML::Node n = root["n"]) {
    if (s.search == "grid") r.fail(n, "n: the number of points is for random and sobol searches");
    s.n = int(r.integer(n, "n", 1, 1000000));
  } else if (s.search != "grid") {
    throw SpecError(path + ": search: " + s.search + " needs n: (the number of points)");
  }
  if (const YAML::Node n = root["search_seed"])
    s.search_seed = uint64_t(r.integer(n, "search_seed", 0, int64_t(1) << 62));

  // No params: one point, the base itself, once per seed (a grid search only).
  const YAML::Node params = root["params"] ? root["params"] : YAML::Node(YAML::NodeType::Map);
  if (!params.IsMap() || (root["params"] && params.size() == 0))
    r.fail(params, "params: expected a map of swept keys (key: [values] or key: {min, max})");
  if (params.size() == 0 && s.search != "grid")
    throw SpecError(path + ": search: " + s.search + " needs params: (the keys to draw)");
  std::set<std::string> keys;
  for (const auto& kv : params) {
    SweepParam p;
    p.key = kv.first.as<std::string>();
    p.line = kv.first.Mark().line + 1;
    if (!keys.insert(p.key).second) r.fail(kv.first, "params: '" + p.key + "' is given twice");
    const ConfigKey* k = check_key(kv.first, p.key);
    for (const auto& a : s.set)
      if (a.rfind(p.key + "=", 0) == 0) r.fail(kv.first, p.key + ": both swept and fixed in set:");
    const std::string where = "params." + p.key;
    const YAML::Node& v = kv.second;
    if (v.IsSequence()) {
      std::set<std::string> uniq;
      for (const auto& x : v) {
        const std::string t = r.scalar(x, where);
        if (!uniq.insert(t).second) r.fail(x, where + ": '" + t + "' is listed twice");
        check_value(x, p.key, t);
        p.values.push_back(t);
      }
      if (p.values.empty()) r.fail(v, where + ": the list is empty");
    } else if (v.IsMap()) {
      for (const auto& f : v) {
        const std::string fk = f.first.as<std::string>();
        if (fk != "min" && fk != "max" && fk != "log" && fk != "num")
          r.fail(f.first, where + "." + fk + ": unknown key (min, max, log, num)");
      }
      if (!v["min"] || !v["max"]) r.fail(v, where + ": a range needs min: and max:");
      if (!k || (k->type != ConfigKey::Type::kFloat && k->type != ConfigKey::Type::kInt &&
                 k->type != ConfigKey::Type::kInt64))
        r.fail(v, where + ": a range needs a numeric key; give a list of values");
      p.range = true;
      p.integer = k->type != ConfigKey::Type::kFloat;
      p.min = r.number(v["min"], where + ".min");
      p.max = r.number(v["max"], where + ".max");
      if (!(p.min < p.max))
        r.fail(v, where + ": min (" + fmt_value(p.min, false) + ") must be below max (" +
                      fmt_value(p.max, false) + ")");
      if (v["log"]) {
        const std::string l = r.scalar(v["log"], where + ".log");
        if (l != "true" && l != "false")
          r.fail(v["log"], where + ".log: '" + l + "' is not true or false");
        p.log = l == "true";
        if (p.log && p.min <= 0)
          r.fail(v, where + ": a log range needs min > 0 (min is " + fmt_value(p.min, false) + ")");
      }
      if (p.min < k->min || p.max > k->max)
        r.fail(v, where + ": [" + fmt_value(p.min, false) + ", " + fmt_value(p.max, false) +
                      "] leaves the key's allowed range " + schema.describe_range(*k));
      if (v["num"]) {
        if (s.search != "grid") r.fail(v["num"], where + ".num: grid points are for search: grid");
        p.num = int(r.integer(v["num"], where + ".num", 2, 100000));
      } else if (s.search == "grid") {
        r.fail(v,
               where + ": a range in a grid search needs num: (its grid points), or give a list");
      }
    } else {
      r.fail(v, where + ": expected a list of values or a range {min, max}");
    }
    s.params.push_back(std::move(p));
  }

  read_metric(r, root["metric"], "metric", s.metric, s.maximize);
  if (const YAML::Node t = root["tiebreak"])
    read_metric(r, t, "tiebreak", s.tiebreak, s.tiebreak_maximize);

  if (const YAML::Node h = root["halving"]) {
    if (!h.IsMap()) r.fail(h, "halving: expected {eta: 3, min_budget: N}");
    for (const auto& f : h) {
      const std::string fk = f.first.as<std::string>();
      if (fk != "eta" && fk != "min_budget" && fk != "mode")
        r.fail(f.first, "halving." + fk + ": unknown key (eta, min_budget, mode)");
    }
    s.halving = true;
    if (h["eta"]) {
      s.eta = r.number(h["eta"], "halving.eta");
      if (!(s.eta > 1.0 && s.eta <= 100.0))
        r.fail(h["eta"], "halving.eta: " + fmt_value(s.eta, false) + " is out of range (1, 100]");
    }
    if (h["mode"]) {
      const std::string m = r.scalar(h["mode"], "halving.mode");
      if (m != "sync" && m != "async")
        r.fail(h["mode"], "halving.mode: '" + m + "' is not sync or async");
      s.async = m == "async";
    }
    if (!h["min_budget"]) r.fail(h, "halving: needs min_budget: (env steps of the first rung)");
    s.min_budget = r.integer(h["min_budget"], "halving.min_budget", 1, s.budget);
    if (double(s.min_budget) * s.eta > double(s.budget))
      r.fail(h["min_budget"], "halving.min_budget: " + std::to_string(s.min_budget) +
                                  " leaves a single rung: it must be at most budget / eta (" +
                                  std::to_string(int64_t(double(s.budget) / s.eta)) + ")");
  }
  try {
    s.frame_hash = sha256_hex(canonical_frame(s));
  } catch (const ConfigError& e) {
    r.fail(root["base"], std::string("base: ") + e.what());
  }
  s.hash = sha256_hex(canonical(s));
  return s;
}

std::vector<SweepPoint> expand_points(const SweepSpec& s) {
  std::vector<SweepPoint> pts;
  std::set<std::string> seen;
  auto add = [&](SweepPoint p) {
    if (seen.insert(p.label()).second) pts.push_back(std::move(p));
  };
  const size_t d = s.params.size();
  if (s.search == "grid") {
    std::vector<std::vector<std::string>> axes;
    size_t total = 1;
    for (const auto& p : s.params) {
      axes.push_back(axis(p));
      total *= axes.back().size();
      if (total > 1000000) throw SpecError(s.path + ": the grid has more than 1 000 000 points");
    }
    std::vector<size_t> idx(d, 0);
    for (size_t n = 0; n < total; ++n) {
      SweepPoint pt;
      for (size_t j = 0; j < d; ++j) pt.values.emplace_back(s.params[j].key, axes[j][idx[j]]);
      add(std::move(pt));
      for (size_t j = d; j-- > 0;) {  // the last key fastest
        if (++idx[j] < axes[j].size()) break;
        idx[j] = 0;
      }
    }
  } else if (s.search == "random") {
    std::mt19937_64 g(s.search_seed);  // fully specified by the standard: the same on every host
    for (int i = 0; i < s.n; ++i) {
      SweepPoint pt;
      for (const auto& p : s.params)
        pt.values.emplace_back(p.key, draw(p, double(g() >> 11) * 0x1.0p-53));
      add(std::move(pt));
    }
  } else {  // sobol: Boost.Random's Sobol sequence (Joe and Kuo's direction numbers)
    boost::random::sobol q(d);
    q.seed(s.search_seed);  // Boost skips the first point (all zeros: every range's min)
    const double scale = 1.0 / (double(q.max()) - double(q.min()) + 1.0);
    for (int i = 0; i < s.n; ++i) {
      SweepPoint pt;
      for (const auto& p : s.params)
        pt.values.emplace_back(p.key, draw(p, double(q() - q.min()) * scale));
      add(std::move(pt));
    }
  }
  return pts;
}

RunConfig trial_config(const SweepSpec& s, const SweepPoint& point, int64_t seed, int threads) {
  std::vector<std::string> ov = s.set;
  for (const auto& [k, v] : point.values) ov.push_back(k + "=" + v);
  ov.push_back("train.steps=" + std::to_string(s.budget));
  ov.push_back("run.seed=" + std::to_string(seed));
  ov.push_back("run.threads=" + std::to_string(threads));
  try {
    RunConfig c =
        resolve_run_config(s.base_is_file ? "" : s.base, s.base_is_file ? s.base : "", ov);
    if (s.needs_eval() && c.train.eval_episodes <= 0)
      throw ConfigError("the metric " + (is_eval_metric(s.metric) ? s.metric : s.tiebreak) +
                        " needs an evaluation, but train.eval_episodes is 0");
    return c;
  } catch (const ConfigError& e) {
    std::string m = e.what();
    if (m.rfind("command line: ", 0) == 0) m = m.substr(14);
    throw SpecError(s.path + ": point " + point.label() + ", seed " + std::to_string(seed) + ": " +
                    m);
  }
}

}  // namespace batchnav
