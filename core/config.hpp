// The configuration tree: every parameter is a dotted key (`sensor.noise`, `reward.arrive`)
// bound to a field of a plain settings struct, with its type, allowed range and a line of help.
// Values come from defaults, then a YAML file (nested maps flatten to dotted keys), then
// `key=value` overrides from the command line. Anything unknown or out of range is rejected
// with a message naming the key, the value, the allowed range and where it came from.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

namespace batchnav {

class ConfigError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct ConfigKey {
  enum class Type { kFloat, kInt, kInt64, kBool, kString };
  std::string name;
  Type type;
  void* field;
  double min = 0.0, max = 0.0;       // inclusive, numbers only
  std::vector<std::string> choices;  // strings only; empty = any
  std::string help;
};

class ConfigSchema {
 public:
  void add(const std::string& name, float* f, double min, double max, const std::string& help);
  void add(const std::string& name, int* f, int min, int max, const std::string& help);
  void add(const std::string& name, int64_t* f, int64_t min, int64_t max, const std::string& help);
  void add(const std::string& name, bool* f, const std::string& help);
  void add(const std::string& name, std::string* f, std::vector<std::string> choices,
           const std::string& help);

  const std::vector<ConfigKey>& keys() const { return keys_; }
  const ConfigKey* find(const std::string& name) const;

  // Sets one key from text. `where` names the source for error messages ("command line",
  // "run.yaml:12").
  void set(const std::string& name, const std::string& value, const std::string& where) const;
  // Parses "key=value".
  void set_override(const std::string& assignment) const;
  // Applies every scalar of a YAML file; nested maps become dotted keys.
  void load_yaml_file(const std::string& path) const;

  std::string value_text(const ConfigKey& k) const;
  std::string describe_range(const ConfigKey& k) const;
  // The whole tree as YAML, one key per line with its value, grouped by prefix.
  std::string to_yaml(bool with_help = false) const;

 private:
  std::vector<ConfigKey> keys_;
};

// Reads the value a YAML file gives a top-level or dotted key, if any, without applying it.
// (Used to find the world preset before the rest of the file is applied on top of it.)
bool yaml_file_lookup(const std::string& path, const std::string& dotted_key, std::string& value);

}  // namespace batchnav
