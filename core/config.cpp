#include "core/config.hpp"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>

namespace batchnav {

namespace {

std::string format_number(double v) {
  std::ostringstream os;
  os.precision(9);
  os << v;
  return os.str();
}

size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (size_t j = 1; j <= b.size(); ++j)
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] != b[j - 1])});
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

bool parse_double(const std::string& s, double& out) {
  if (s.empty()) return false;
  char* end = nullptr;
  out = std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size();
}

bool parse_int64(const std::string& s, int64_t& out) {
  const char* b = s.data();
  const char* e = b + s.size();
  if (b != e && *b == '+') ++b;
  auto [p, ec] = std::from_chars(b, e, out);
  return ec == std::errc() && p == e && b != e;
}

}  // namespace

void ConfigSchema::add(const std::string& name, float* f, double min, double max,
                       const std::string& help) {
  keys_.push_back({name, ConfigKey::Type::kFloat, f, min, max, {}, help});
}
void ConfigSchema::add(const std::string& name, int* f, int min, int max, const std::string& help) {
  keys_.push_back({name, ConfigKey::Type::kInt, f, double(min), double(max), {}, help});
}
void ConfigSchema::add(const std::string& name, int64_t* f, int64_t min, int64_t max,
                       const std::string& help) {
  keys_.push_back({name, ConfigKey::Type::kInt64, f, double(min), double(max), {}, help});
}
void ConfigSchema::add(const std::string& name, bool* f, const std::string& help) {
  keys_.push_back({name, ConfigKey::Type::kBool, f, 0, 1, {}, help});
}
void ConfigSchema::add(const std::string& name, std::string* f, std::vector<std::string> choices,
                       const std::string& help) {
  keys_.push_back({name, ConfigKey::Type::kString, f, 0, 0, std::move(choices), help});
}

const ConfigKey* ConfigSchema::find(const std::string& name) const {
  for (const auto& k : keys_)
    if (k.name == name) return &k;
  return nullptr;
}

std::string ConfigSchema::describe_range(const ConfigKey& k) const {
  switch (k.type) {
    case ConfigKey::Type::kFloat:
      return "a number in [" + format_number(k.min) + ", " + format_number(k.max) + "]";
    case ConfigKey::Type::kInt:
    case ConfigKey::Type::kInt64: {
      const auto hi = k.max >= 9.2e18 ? std::string("2^63 - 1") : std::to_string(int64_t(k.max));
      return "an integer in [" + std::to_string(int64_t(k.min)) + ", " + hi + "]";
    }
    case ConfigKey::Type::kBool:
      return "true or false";
    case ConfigKey::Type::kString: {
      if (k.choices.empty()) return "any text";
      std::string s = "one of";
      for (const auto& c : k.choices) s += " " + c;
      return s;
    }
  }
  return "";
}

void ConfigSchema::set(const std::string& name, const std::string& value,
                       const std::string& where) const {
  const ConfigKey* k = find(name);
  if (!k) {
    for (const auto& c : keys_)
      if (c.name.rfind(name + ".", 0) == 0)
        throw ConfigError(where + ": '" + name + "' is a group of keys, not a value; set " + name +
                          ".<key> (for example " + c.name + ")");
    std::string best;
    size_t best_d = 1000;
    for (const auto& c : keys_) {
      const size_t d = edit_distance(name, c.name);
      if (d < best_d) best_d = d, best = c.name;
    }
    // Names a user may bring from elsewhere, and the key that does their job here.
    static const std::pair<const char*, const char*> kKnownAs[] = {{"world.map", "map.file"},
                                                                   {"world.file", "map.file"}};
    for (const auto& [other, ours] : kKnownAs)
      if (name == other && find(ours)) best = ours, best_d = 0;
    std::string msg = where + ": unknown config key '" + name + "'";
    if (best_d <= 3) msg += " (did you mean '" + best + "'?)";
    msg +=
        "; `batchnav config --describe` lists the simulator's keys, `batchnav train "
        "--print-config --describe` the training keys as well";
    throw ConfigError(msg);
  }
  auto bad = [&] {
    return ConfigError(where + ": invalid value '" + value + "' for " + name + ": expected " +
                       describe_range(*k));
  };
  switch (k->type) {
    case ConfigKey::Type::kFloat: {
      double v;
      if (!parse_double(value, v) || !std::isfinite(v) || v < k->min || v > k->max) throw bad();
      *static_cast<float*>(k->field) = float(v);
      break;
    }
    case ConfigKey::Type::kInt:
    case ConfigKey::Type::kInt64: {
      int64_t v;
      if (!parse_int64(value, v) || double(v) < k->min || double(v) > k->max) throw bad();
      if (k->type == ConfigKey::Type::kInt)
        *static_cast<int*>(k->field) = int(v);
      else
        *static_cast<int64_t*>(k->field) = v;
      break;
    }
    case ConfigKey::Type::kBool: {
      std::string l = value;
      std::transform(l.begin(), l.end(), l.begin(), ::tolower);
      bool v;
      if (l == "true" || l == "1" || l == "yes" || l == "on")
        v = true;
      else if (l == "false" || l == "0" || l == "no" || l == "off")
        v = false;
      else
        throw bad();
      *static_cast<bool*>(k->field) = v;
      break;
    }
    case ConfigKey::Type::kString:
      if (!k->choices.empty() &&
          std::find(k->choices.begin(), k->choices.end(), value) == k->choices.end())
        throw bad();
      *static_cast<std::string*>(k->field) = value;
      break;
  }
}

void ConfigSchema::set_override(const std::string& assignment) const {
  const auto eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw ConfigError("command line: expected key=value, got '" + assignment + "'");
  set(assignment.substr(0, eq), assignment.substr(eq + 1), "command line");
}

namespace {

// `seen`: the dotted keys set so far and the line of each, so that a key given twice (the same
// name twice in one map, or `reward: {arrive: ..}` beside `reward.arrive: ..`) is an error
// rather than the last one silently winning.
void walk_yaml(const ConfigSchema& schema, const YAML::Node& node, const std::string& prefix,
               const std::string& path, std::map<std::string, int>& seen, int key_line) {
  const int line = node.Mark().line + 1;
  const std::string where = path + ":" + std::to_string(line);
  if (node.IsMap()) {
    std::map<std::string, int> names;  // this map's own keys (a map given twice, too)
    for (const auto& kv : node) {
      const int entry_line = kv.first.Mark().line + 1;
      if (!kv.first.IsScalar())
        throw ConfigError(path + ":" + std::to_string(entry_line) + ": a key must be a plain name");
      const std::string key = kv.first.Scalar();
      const auto [it, fresh] = names.emplace(key, entry_line);
      if (!fresh)
        throw ConfigError(path + ":" + std::to_string(entry_line) + ": key '" +
                          (prefix.empty() ? key : prefix + "." + key) +
                          "' is given twice (also at line " + std::to_string(it->second) + ")");
      walk_yaml(schema, kv.second, prefix.empty() ? key : prefix + "." + key, path, seen,
                entry_line);
    }
    return;
  }
  if (!prefix.empty()) {
    const auto [it, fresh] = seen.emplace(prefix, key_line);
    if (!fresh)
      throw ConfigError(path + ":" + std::to_string(key_line) + ": key '" + prefix +
                        "' is given twice (also at line " + std::to_string(it->second) + ")");
  }
  if (node.IsScalar()) {
    schema.set(prefix, node.Scalar(), where);
  } else if (node.IsNull()) {
    if (!prefix.empty()) throw ConfigError(where + ": key '" + prefix + "' has no value");
  } else {
    throw ConfigError(where + ": key '" + prefix + "' must be a single value, not a list");
  }
}

YAML::Node load_yaml(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw ConfigError(path + ": cannot open config file");
  try {
    return YAML::Load(in);
  } catch (const YAML::Exception& e) {
    throw ConfigError(path + ":" + std::to_string(e.mark.line + 1) +
                      ": YAML syntax error: " + e.msg);
  }
}

}  // namespace

void ConfigSchema::load_yaml_file(const std::string& path) const {
  const YAML::Node root = load_yaml(path);
  if (!root.IsMap() && !root.IsNull())
    throw ConfigError(path + ": the top level must be a map of keys");
  std::map<std::string, int> seen;
  walk_yaml(*this, root, "", path, seen, 0);
}

bool yaml_file_lookup(const std::string& path, const std::string& dotted_key, std::string& value) {
  YAML::Node node = load_yaml(path);
  std::string rest = dotted_key;
  if (node.IsMap() && node[dotted_key] && node[dotted_key].IsScalar()) {
    value = node[dotted_key].Scalar();
    return true;
  }
  while (node.IsMap()) {
    const auto dot = rest.find('.');
    const std::string head = rest.substr(0, dot);
    if (!node[head]) return false;
    node = node[head];
    if (dot == std::string::npos) {
      if (!node.IsScalar()) return false;
      value = node.Scalar();
      return true;
    }
    rest = rest.substr(dot + 1);
  }
  return false;
}

std::string ConfigSchema::value_text(const ConfigKey& k) const {
  switch (k.type) {
    case ConfigKey::Type::kFloat: {
      // Shortest text that reads back as the same float (0.2, not 0.200000003).
      char buf[32];
      const auto r = std::to_chars(buf, buf + sizeof buf, *static_cast<const float*>(k.field));
      return std::string(buf, r.ptr);
    }
    case ConfigKey::Type::kInt:
      return std::to_string(*static_cast<const int*>(k.field));
    case ConfigKey::Type::kInt64:
      return std::to_string(*static_cast<const int64_t*>(k.field));
    case ConfigKey::Type::kBool:
      return *static_cast<const bool*>(k.field) ? "true" : "false";
    case ConfigKey::Type::kString:
      return *static_cast<const std::string*>(k.field);
  }
  return "";
}

std::string ConfigSchema::to_yaml(bool with_help) const {
  // Keys keep their registration order; keys sharing a first component are grouped under it.
  std::vector<std::string> groups;
  std::map<std::string, std::vector<const ConfigKey*>> by_group;
  for (const auto& k : keys_) {
    const auto dot = k.name.find('.');
    const std::string g = dot == std::string::npos ? "" : k.name.substr(0, dot);
    if (!by_group.count(g)) groups.push_back(g);
    by_group[g].push_back(&k);
  }
  std::ostringstream os;
  for (const auto& g : groups) {
    if (!g.empty()) os << g << ":\n";
    for (const ConfigKey* k : by_group[g]) {
      const std::string leaf = g.empty() ? k->name : k->name.substr(g.size() + 1);
      std::string v = value_text(*k);
      if (k->type == ConfigKey::Type::kString) v = "\"" + v + "\"";
      os << (g.empty() ? "" : "  ") << leaf << ": " << v;
      if (with_help) os << "  # " << k->help << " (" << describe_range(*k) << ")";
      os << "\n";
    }
  }
  return os.str();
}

}  // namespace batchnav
