#include "learners/safetensors.hpp"

#include <algorithm>
#include <array>
#include <bit>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <set>
#include <utility>

#include "core/atomic_file.hpp"

namespace batchnav {

static_assert(std::numeric_limits<float>::is_iec559 && sizeof(float) == 4);
static_assert(std::endian::native == std::endian::little,
              "safetensors I/O copies float bytes as they are: it needs a little-endian host");

namespace {

constexpr uint64_t kMaxHeaderBytes = 100'000'000;  // the reference implementation's limit
constexpr int kMaxJsonDepth = 32;

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw CheckpointError(path + ": " + what);
}

std::string shape_str(const std::vector<int64_t>& shape) {
  std::string s = "[";
  for (size_t i = 0; i < shape.size(); ++i) {
    if (i) s += ", ";
    s += std::to_string(shape[i]);
  }
  return s + "]";
}

std::string offsets_str(uint64_t begin, uint64_t end) {
  std::string s = "[";
  s += std::to_string(begin);
  s += ", ";
  s += std::to_string(end);
  return s + "]";
}

// Offset of the first byte of s that does not start a well-formed UTF-8 sequence (no overlong
// forms, no surrogates, nothing past U+10FFFF), or npos when s is valid UTF-8.
size_t utf8_invalid_at(const std::string& s) {
  const size_t n = s.size();
  size_t i = 0;
  while (i < n) {
    const auto c = static_cast<unsigned char>(s[i]);
    if (c < 0x80) {
      ++i;
      continue;
    }
    size_t len;
    uint32_t cp, min;
    if ((c & 0xE0) == 0xC0) {
      len = 2, cp = c & 0x1Fu, min = 0x80;
    } else if ((c & 0xF0) == 0xE0) {
      len = 3, cp = c & 0x0Fu, min = 0x800;
    } else if ((c & 0xF8) == 0xF0) {
      len = 4, cp = c & 0x07u, min = 0x10000;
    } else {
      return i;
    }
    if (n - i < len) return i;
    for (size_t k = 1; k < len; ++k) {
      const auto d = static_cast<unsigned char>(s[i + k]);
      if ((d & 0xC0) != 0x80) return i;
      cp = (cp << 6) | (d & 0x3Fu);
    }
    if (cp < min || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return i;
    i += len;
  }
  return std::string::npos;
}

// ---------------------------------------------------------------------------------------------
// A strict JSON reader for the header: objects, arrays, strings, integers, true/false/null.
// Numbers with a fraction or an exponent are rejected (the header never needs them), as are
// duplicate object keys. The input must already be valid UTF-8.

struct JsonError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

struct Json {
  enum class Kind { kNull, kBool, kInt, kString, kArray, kObject };
  Kind kind = Kind::kNull;
  bool boolean = false;
  bool negative = false;  // kInt: the value is -magnitude
  uint64_t magnitude = 0;
  std::string str;
  std::vector<std::string> keys;  // kObject, in document order
  std::vector<Json> items;        // kArray elements, or kObject values (parallel to keys)

  const Json* member(const std::string& key) const {
    for (size_t i = 0; i < keys.size(); ++i)
      if (keys[i] == key) return &items[i];
    return nullptr;
  }
};

const char* kind_name(Json::Kind k) {
  switch (k) {
    case Json::Kind::kNull:
      return "null";
    case Json::Kind::kBool:
      return "a boolean";
    case Json::Kind::kInt:
      return "a number";
    case Json::Kind::kString:
      return "a string";
    case Json::Kind::kArray:
      return "an array";
    case Json::Kind::kObject:
      return "an object";
  }
  return "?";
}

class JsonReader {
 public:
  explicit JsonReader(const std::string& text) : s_(text) {}

  Json parse_document() {
    skip_ws();
    Json v = value(0);
    skip_ws();
    if (pos_ != s_.size()) error("unexpected text after the JSON value");
    return v;
  }

 private:
  [[noreturn]] void error(const std::string& what) const {
    throw JsonError(what + " at byte " + std::to_string(pos_));
  }
  bool at_end() const { return pos_ >= s_.size(); }
  char peek() const { return s_[pos_]; }
  void skip_ws() {
    while (!at_end() && (peek() == ' ' || peek() == '\t' || peek() == '\n' || peek() == '\r'))
      ++pos_;
  }
  void expect(char c) {
    if (at_end()) error(std::string("expected '") + c + "' but the header ends");
    if (peek() != c) error(std::string("expected '") + c + "'");
    ++pos_;
  }

  Json value(int depth) {
    if (depth > kMaxJsonDepth) error("nested too deeply");
    if (at_end()) error("expected a value but the header ends");
    const char c = peek();
    if (c == '{') return object(depth);
    if (c == '[') return array(depth);
    if (c == '"') {
      Json v;
      v.kind = Json::Kind::kString;
      v.str = string();
      return v;
    }
    if (c == '-' || (c >= '0' && c <= '9')) return number();
    const bool is_true = literal("true");
    if (is_true || literal("false")) {
      Json v;
      v.kind = Json::Kind::kBool;
      v.boolean = is_true;
      return v;
    }
    if (literal("null")) return Json{};
    if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7F)
      error("unexpected byte " + std::to_string(static_cast<unsigned char>(c)));
    error(std::string("unexpected character '") + c + "'");
  }

  bool literal(const char* word) {
    const size_t n = std::strlen(word);
    if (s_.compare(pos_, n, word) != 0) return false;
    pos_ += n;
    return true;
  }

  Json object(int depth) {
    Json v;
    v.kind = Json::Kind::kObject;
    std::set<std::string> seen;
    ++pos_;  // '{'
    skip_ws();
    if (!at_end() && peek() == '}') {
      ++pos_;
      return v;
    }
    for (;;) {
      skip_ws();
      if (at_end() || peek() != '"') error("expected a string key");
      const size_t key_pos = pos_;
      std::string key = string();
      if (!seen.insert(key).second) {
        pos_ = key_pos;
        error("duplicate key '" + key + "'");
      }
      skip_ws();
      expect(':');
      skip_ws();
      v.keys.push_back(std::move(key));
      v.items.push_back(value(depth + 1));
      skip_ws();
      if (at_end()) error("expected ',' or '}' but the header ends");
      if (peek() == '}') {
        ++pos_;
        return v;
      }
      if (peek() != ',') error("expected ',' or '}'");
      ++pos_;
    }
  }

  Json array(int depth) {
    Json v;
    v.kind = Json::Kind::kArray;
    ++pos_;  // '['
    skip_ws();
    if (!at_end() && peek() == ']') {
      ++pos_;
      return v;
    }
    for (;;) {
      skip_ws();
      v.items.push_back(value(depth + 1));
      skip_ws();
      if (at_end()) error("expected ',' or ']' but the header ends");
      if (peek() == ']') {
        ++pos_;
        return v;
      }
      if (peek() != ',') error("expected ',' or ']'");
      ++pos_;
    }
  }

  Json number() {
    Json v;
    v.kind = Json::Kind::kInt;
    if (peek() == '-') {
      v.negative = true;
      ++pos_;
    }
    if (at_end() || peek() < '0' || peek() > '9') error("invalid number");
    if (peek() == '0' && pos_ + 1 < s_.size() && s_[pos_ + 1] >= '0' && s_[pos_ + 1] <= '9')
      error("invalid number (leading zero)");
    while (!at_end() && peek() >= '0' && peek() <= '9') {
      const auto d = static_cast<uint64_t>(peek() - '0');
      if (v.magnitude > (std::numeric_limits<uint64_t>::max() - d) / 10) error("integer too large");
      v.magnitude = v.magnitude * 10 + d;
      ++pos_;
    }
    if (!at_end() && (peek() == '.' || peek() == 'e' || peek() == 'E'))
      error("non-integer numbers are not supported");
    return v;
  }

  uint32_t hex4() {
    uint32_t cp = 0;
    for (int k = 0; k < 4; ++k, ++pos_) {
      if (at_end()) error("\\u escape cut short by the end of the header");
      const char h = peek();
      uint32_t d;
      if (h >= '0' && h <= '9') {
        d = uint32_t(h - '0');
      } else if (h >= 'a' && h <= 'f') {
        d = uint32_t(h - 'a' + 10);
      } else if (h >= 'A' && h <= 'F') {
        d = uint32_t(h - 'A' + 10);
      } else {
        error("bad hex digit in \\u escape");
      }
      cp = cp * 16 + d;
    }
    return cp;
  }

  static void append_utf8(std::string& out, uint32_t cp) {
    if (cp < 0x80) {
      out += char(cp);
    } else if (cp < 0x800) {
      out += char(0xC0 | (cp >> 6));
      out += char(0x80 | (cp & 0x3F));
    } else if (cp < 0x10000) {
      out += char(0xE0 | (cp >> 12));
      out += char(0x80 | ((cp >> 6) & 0x3F));
      out += char(0x80 | (cp & 0x3F));
    } else {
      out += char(0xF0 | (cp >> 18));
      out += char(0x80 | ((cp >> 12) & 0x3F));
      out += char(0x80 | ((cp >> 6) & 0x3F));
      out += char(0x80 | (cp & 0x3F));
    }
  }

  std::string string() {
    std::string out;
    ++pos_;  // opening quote
    for (;;) {
      if (at_end()) error("unterminated string");
      const char c = peek();
      if (c == '"') {
        ++pos_;
        return out;
      }
      if (static_cast<unsigned char>(c) < 0x20) error("unescaped control character in a string");
      if (c != '\\') {
        out += c;
        ++pos_;
        continue;
      }
      ++pos_;
      if (at_end()) error("unterminated string");
      const char e = peek();
      ++pos_;
      switch (e) {
        case '"':
          out += '"';
          break;
        case '\\':
          out += '\\';
          break;
        case '/':
          out += '/';
          break;
        case 'b':
          out += '\b';
          break;
        case 'f':
          out += '\f';
          break;
        case 'n':
          out += '\n';
          break;
        case 'r':
          out += '\r';
          break;
        case 't':
          out += '\t';
          break;
        case 'u': {
          uint32_t cp = hex4();
          if (cp >= 0xDC00 && cp <= 0xDFFF) error("unpaired low surrogate in \\u escape");
          if (cp >= 0xD800 && cp <= 0xDBFF) {
            if (s_.compare(pos_, 2, "\\u") != 0) error("unpaired high surrogate in \\u escape");
            pos_ += 2;
            const uint32_t lo = hex4();
            if (lo < 0xDC00 || lo > 0xDFFF) error("unpaired high surrogate in \\u escape");
            cp = 0x10000 + ((cp - 0xD800) << 10) + (lo - 0xDC00);
          }
          append_utf8(out, cp);
          break;
        }
        default:
          --pos_;
          error("invalid escape in a string");
      }
    }
  }

  const std::string& s_;
  size_t pos_ = 0;
};

void append_json_string(std::string& out, const std::string& s) {
  static const char* kHex = "0123456789abcdef";
  out += '"';
  for (const char c : s) {
    switch (c) {
      case '"':
        out += "\\\"";
        break;
      case '\\':
        out += "\\\\";
        break;
      case '\b':
        out += "\\b";
        break;
      case '\f':
        out += "\\f";
        break;
      case '\n':
        out += "\\n";
        break;
      case '\r':
        out += "\\r";
        break;
      case '\t':
        out += "\\t";
        break;
      default:
        if (static_cast<unsigned char>(c) < 0x20) {
          out += "\\u00";
          out += kHex[(c >> 4) & 0xF];
          out += kHex[c & 0xF];
        } else {
          out += c;
        }
    }
  }
  out += '"';
}

// Element count of a shape, or false when a dimension is negative or the byte size (4 per
// element) would not fit in 64 bits.
bool element_count(const std::vector<int64_t>& shape, uint64_t& count) {
  count = 1;
  for (const int64_t d : shape)
    if (d < 0) return false;
  for (const int64_t d : shape) {
    if (d == 0) {
      count = 0;
      return true;
    }
  }
  for (const int64_t d : shape) {
    if (count > std::numeric_limits<uint64_t>::max() / 4 / uint64_t(d)) return false;
    count *= uint64_t(d);
  }
  return true;
}

// A non-negative JSON integer, or a CheckpointError naming what it is.
uint64_t to_unsigned(const std::string& path, const std::string& what, const Json& v) {
  if (v.kind != Json::Kind::kInt)
    fail(path, what + " must be an integer, not " + kind_name(v.kind));
  if (v.negative && v.magnitude != 0) fail(path, what + " must not be negative");
  return v.magnitude;
}

void put_le64(std::string& out, uint64_t v) {
  for (int i = 0; i < 8; ++i) out += char((v >> (8 * i)) & 0xFF);
}

// ---------------------------------------------------------------------------------------------
// SHA-256 (FIPS 180-4).

class Sha256 {
 public:
  void update(const unsigned char* p, size_t n) {
    total_ += n;
    if (fill_) {
      const size_t take = std::min(n, size_t(64) - fill_);
      std::memcpy(block_.data() + fill_, p, take);
      fill_ += take, p += take, n -= take;
      if (fill_ < 64) return;
      compress(block_.data());
      fill_ = 0;
    }
    for (; n >= 64; p += 64, n -= 64) compress(p);
    std::memcpy(block_.data(), p, n);
    fill_ = n;
  }

  std::string hex() {
    const uint64_t bits = total_ * 8;
    const unsigned char pad = 0x80;
    update(&pad, 1);
    const unsigned char zero = 0;
    while (fill_ != 56) update(&zero, 1);
    unsigned char len[8];
    for (int i = 0; i < 8; ++i) len[i] = static_cast<unsigned char>(bits >> (56 - 8 * i));
    update(len, 8);
    static const char* kHex = "0123456789abcdef";
    std::string out;
    for (const uint32_t w : h_)
      for (int i = 28; i >= 0; i -= 4) out += kHex[(w >> i) & 0xF];
    return out;
  }

 private:
  void compress(const unsigned char* p) {
    static constexpr std::array<uint32_t, 64> kK = {
        0x428a2f98, 0x71374491, 0xb5c0fbcf, 0xe9b5dba5, 0x3956c25b, 0x59f111f1, 0x923f82a4,
        0xab1c5ed5, 0xd807aa98, 0x12835b01, 0x243185be, 0x550c7dc3, 0x72be5d74, 0x80deb1fe,
        0x9bdc06a7, 0xc19bf174, 0xe49b69c1, 0xefbe4786, 0x0fc19dc6, 0x240ca1cc, 0x2de92c6f,
        0x4a7484aa, 0x5cb0a9dc, 0x76f988da, 0x983e5152, 0xa831c66d, 0xb00327c8, 0xbf597fc7,
        0xc6e00bf3, 0xd5a79147, 0x06ca6351, 0x14292967, 0x27b70a85, 0x2e1b2138, 0x4d2c6dfc,
        0x53380d13, 0x650a7354, 0x766a0abb, 0x81c2c92e, 0x92722c85, 0xa2bfe8a1, 0xa81a664b,
        0xc24b8b70, 0xc76c51a3, 0xd192e819, 0xd6990624, 0xf40e3585, 0x106aa070, 0x19a4c116,
        0x1e376c08, 0x2748774c, 0x34b0bcb5, 0x391c0cb3, 0x4ed8aa4a, 0x5b9cca4f, 0x682e6ff3,
        0x748f82ee, 0x78a5636f, 0x84c87814, 0x8cc70208, 0x90befffa, 0xa4506ceb, 0xbef9a3f7,
        0xc67178f2};
    uint32_t w[64];
    for (int i = 0; i < 16; ++i)
      w[i] = uint32_t(p[4 * i]) << 24 | uint32_t(p[4 * i + 1]) << 16 | uint32_t(p[4 * i + 2]) << 8 |
             uint32_t(p[4 * i + 3]);
    for (int i = 16; i < 64; ++i) {
      const uint32_t s0 = std::rotr(w[i - 15], 7) ^ std::rotr(w[i - 15], 18) ^ (w[i - 15] >> 3);
      const uint32_t s1 = std::rotr(w[i - 2], 17) ^ std::rotr(w[i - 2], 19) ^ (w[i - 2] >> 10);
      w[i] = w[i - 16] + s0 + w[i - 7] + s1;
    }
    uint32_t a = h_[0], b = h_[1], c = h_[2], d = h_[3], e = h_[4], f = h_[5], g = h_[6], h = h_[7];
    for (int i = 0; i < 64; ++i) {
      const uint32_t s1 = std::rotr(e, 6) ^ std::rotr(e, 11) ^ std::rotr(e, 25);
      const uint32_t ch = (e & f) ^ (~e & g);
      const uint32_t t1 = h + s1 + ch + kK[i] + w[i];
      const uint32_t s0 = std::rotr(a, 2) ^ std::rotr(a, 13) ^ std::rotr(a, 22);
      const uint32_t maj = (a & b) ^ (a & c) ^ (b & c);
      const uint32_t t2 = s0 + maj;
      h = g, g = f, f = e, e = d + t1, d = c, c = b, b = a, a = t1 + t2;
    }
    h_[0] += a, h_[1] += b, h_[2] += c, h_[3] += d, h_[4] += e, h_[5] += f, h_[6] += g, h_[7] += h;
  }

  std::array<uint32_t, 8> h_ = {0x6a09e667, 0xbb67ae85, 0x3c6ef372, 0xa54ff53a,
                                0x510e527f, 0x9b05688c, 0x1f83d9ab, 0x5be0cd19};
  std::array<unsigned char, 64> block_{};
  size_t fill_ = 0;
  uint64_t total_ = 0;
};

}  // namespace

// ---------------------------------------------------------------------------------------------

const NamedTensor* TensorFile::find(const std::string& name) const {
  for (const NamedTensor& t : tensors)
    if (t.name == name) return &t;
  return nullptr;
}

const NamedTensor& TensorFile::at(const std::string& name) const {
  if (const NamedTensor* t = find(name)) return *t;
  std::string msg = (path.empty() ? std::string("tensor file") : path) + ": no tensor named '" +
                    name + "' (it has " + std::to_string(tensors.size()) + " tensor" +
                    (tensors.size() == 1 ? "" : "s");
  constexpr size_t kListed = 8;
  for (size_t i = 0; i < tensors.size() && i < kListed; ++i) {
    msg += i ? ", " : ": ";
    msg += tensors[i].name;
  }
  if (tensors.size() > kListed) msg += ", ...";
  throw CheckpointError(msg + ")");
}

void save_safetensors(const std::string& path, const TensorFile& f) {
  const auto check_utf8 = [&](const std::string& s, const std::string& what) {
    const size_t bad = utf8_invalid_at(s);
    if (bad != std::string::npos)
      fail(path, what + " is not valid UTF-8 (byte " + std::to_string(bad) + ")");
  };

  std::string header = "{";
  if (!f.metadata.empty()) {
    header += "\"__metadata__\":{";
    bool first = true;
    for (const auto& [key, value] : f.metadata) {
      check_utf8(key, "metadata key '" + key + "'");
      check_utf8(value, "metadata value for key '" + key + "'");
      if (!first) header += ',';
      first = false;
      append_json_string(header, key);
      header += ':';
      append_json_string(header, value);
    }
    header += '}';
  }

  std::set<std::string> names;
  uint64_t offset = 0;
  for (const NamedTensor& t : f.tensors) {
    if (t.name.empty()) fail(path, "a tensor has an empty name");
    if (t.name.rfind("__", 0) == 0)
      fail(path, "tensor name '" + t.name + "' is reserved (names must not start with \"__\")");
    check_utf8(t.name, "tensor name '" + t.name + "'");
    if (!names.insert(t.name).second) fail(path, "duplicate tensor name '" + t.name + "'");
    uint64_t count;
    if (!element_count(t.shape, count))
      fail(path,
           "tensor '" + t.name + "': bad shape " + shape_str(t.shape) + " (negative or too large)");
    if (count != t.data.size())
      fail(path, "tensor '" + t.name + "': shape " + shape_str(t.shape) + " has " +
                     std::to_string(count) + " elements but data has " +
                     std::to_string(t.data.size()) + " floats");
    const uint64_t begin = offset;
    offset += count * sizeof(float);
    if (header.size() > 1) header += ',';
    append_json_string(header, t.name);
    header += ":{\"dtype\":\"F32\",\"shape\":[";
    for (size_t i = 0; i < t.shape.size(); ++i) {
      if (i) header += ',';
      header += std::to_string(t.shape[i]);
    }
    header += "],\"data_offsets\":[" + std::to_string(begin) + "," + std::to_string(offset) + "]}";
  }
  header += '}';
  while ((8 + header.size()) % 8 != 0) header += ' ';
  if (header.size() > kMaxHeaderBytes)
    fail(path, "header of " + std::to_string(header.size()) + " bytes exceeds the limit of " +
                   std::to_string(kMaxHeaderBytes));

  std::string prefix;
  put_le64(prefix, header.size());
  try {
    AtomicFile out(path);
    std::ofstream& s = out.stream();
    s.write(prefix.data(), std::streamsize(prefix.size()));
    s.write(header.data(), std::streamsize(header.size()));
    for (const NamedTensor& t : f.tensors)
      s.write(reinterpret_cast<const char*>(t.data.data()),
              std::streamsize(t.data.size() * sizeof(float)));
    out.commit();
  } catch (const CheckpointError&) {
    throw;
  } catch (const std::exception& e) {
    throw CheckpointError(e.what());  // AtomicFile's messages start with the path
  }
}

TensorFile load_safetensors(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) fail(path, "is a directory, not a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open for reading");
  in.seekg(0, std::ios::end);
  const std::streamoff end_pos = in.tellg();
  if (end_pos < 0) fail(path, "cannot determine the file size");
  in.seekg(0, std::ios::beg);
  const auto size = static_cast<uint64_t>(end_pos);

  if (size < 8)
    fail(path, "truncated: file has " + std::to_string(size) +
                   " bytes, fewer than the 8-byte header length");
  unsigned char len_bytes[8];
  if (!in.read(reinterpret_cast<char*>(len_bytes), 8)) fail(path, "read error");
  uint64_t n = 0;
  for (int i = 7; i >= 0; --i) n = (n << 8) | len_bytes[i];
  if (n > size - 8)
    fail(path, "truncated: header length says " + std::to_string(n) + " bytes, file has " +
                   std::to_string(size - 8) + " after the length");
  if (n > kMaxHeaderBytes)
    fail(path, "header length " + std::to_string(n) + " exceeds the limit of " +
                   std::to_string(kMaxHeaderBytes) + " bytes");
  if (n == 0) fail(path, "header is empty");
  std::string header(n, '\0');
  if (!in.read(header.data(), std::streamsize(n))) fail(path, "read error in the header");
  if (const size_t bad = utf8_invalid_at(header); bad != std::string::npos)
    fail(path, "header is not valid UTF-8 (byte " + std::to_string(bad) + " of the header)");

  Json root;
  try {
    root = JsonReader(header).parse_document();
  } catch (const JsonError& e) {
    fail(path, std::string("header is not valid JSON: ") + e.what() + " of the header");
  }
  if (root.kind != Json::Kind::kObject)
    fail(path, std::string("header is ") + kind_name(root.kind) + ", not a JSON object");

  struct Entry {
    NamedTensor tensor;
    uint64_t begin = 0, end = 0;
  };
  std::vector<Entry> entries;
  TensorFile result;
  result.path = path;
  for (size_t k = 0; k < root.keys.size(); ++k) {
    const std::string& name = root.keys[k];
    const Json& v = root.items[k];
    if (name == "__metadata__") {
      if (v.kind != Json::Kind::kObject)
        fail(path, std::string("__metadata__ is ") + kind_name(v.kind) + ", not an object");
      for (size_t m = 0; m < v.keys.size(); ++m) {
        if (v.items[m].kind != Json::Kind::kString)
          fail(path, "__metadata__ value for key '" + v.keys[m] + "' is " +
                         kind_name(v.items[m].kind) + ", not a string");
        result.metadata[v.keys[m]] = v.items[m].str;
      }
      continue;
    }
    if (name.empty()) fail(path, "a tensor has an empty name");
    if (name.rfind("__", 0) == 0)
      fail(path, "unknown reserved key '" + name + "' (only __metadata__ is allowed)");
    const std::string what = "tensor '" + name + "'";
    if (v.kind != Json::Kind::kObject)
      fail(path, what + ": entry is " + kind_name(v.kind) + ", not an object");
    for (const std::string& field : v.keys)
      if (field != "dtype" && field != "shape" && field != "data_offsets")
        fail(path, what + ": unexpected field '" + field + "'");
    const Json* dtype = v.member("dtype");
    const Json* shape = v.member("shape");
    const Json* offsets = v.member("data_offsets");
    if (!dtype) fail(path, what + ": missing field 'dtype'");
    if (!shape) fail(path, what + ": missing field 'shape'");
    if (!offsets) fail(path, what + ": missing field 'data_offsets'");
    if (dtype->kind != Json::Kind::kString)
      fail(path, what + ": dtype is " + kind_name(dtype->kind) + ", not a string");
    if (dtype->str != "F32")
      fail(path, what + ": dtype " + dtype->str + " is not supported (only F32)");
    if (shape->kind != Json::Kind::kArray)
      fail(path, what + ": shape is " + kind_name(shape->kind) + ", not an array");
    if (offsets->kind != Json::Kind::kArray || offsets->items.size() != 2)
      fail(path, what + ": data_offsets must be an array of two integers");

    Entry e;
    e.tensor.name = name;
    for (const Json& d : shape->items) {
      const uint64_t dim = to_unsigned(path, what + ": shape dimension", d);
      if (dim > uint64_t(std::numeric_limits<int64_t>::max()))
        fail(path, what + ": shape dimension " + std::to_string(dim) + " is too large");
      e.tensor.shape.push_back(int64_t(dim));
    }
    uint64_t count;
    if (!element_count(e.tensor.shape, count))
      fail(path, what + ": shape " + shape_str(e.tensor.shape) + " is too large");
    e.begin = to_unsigned(path, what + ": data_offsets", offsets->items[0]);
    e.end = to_unsigned(path, what + ": data_offsets", offsets->items[1]);
    if (e.end < e.begin)
      fail(path, what + ": data_offsets " + offsets_str(e.begin, e.end) + " end before they begin");
    if (e.end - e.begin != count * sizeof(float))
      fail(path, what + ": shape " + shape_str(e.tensor.shape) + " needs " +
                     std::to_string(count * sizeof(float)) + " bytes but data_offsets " +
                     offsets_str(e.begin, e.end) + " span " + std::to_string(e.end - e.begin));
    entries.push_back(std::move(e));
  }

  // The tensors must tile the byte buffer exactly: in offset order, each starts where the
  // previous one ended, the first at 0 and the last at the end of the file.
  const uint64_t buffer = size - 8 - n;
  const Entry* last = nullptr;
  for (const Entry& e : entries)
    if (!last || e.end > last->end) last = &e;
  if (last && last->end > buffer)
    fail(path, "truncated: header says " + std::to_string(last->end) +
                   " bytes of tensors, file has " + std::to_string(buffer) + " (tensor '" +
                   last->tensor.name + "' has data_offsets " + offsets_str(last->begin, last->end) +
                   ")");
  std::stable_sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) {
    return a.begin != b.begin ? a.begin < b.begin : a.end < b.end;
  });
  uint64_t covered = 0;
  for (size_t i = 0; i < entries.size(); ++i) {
    const Entry& e = entries[i];
    if (e.begin < covered)
      fail(path, "tensor '" + e.tensor.name + "' data_offsets " + offsets_str(e.begin, e.end) +
                     " overlap tensor '" + entries[i - 1].tensor.name + "' " +
                     offsets_str(entries[i - 1].begin, entries[i - 1].end));
    if (e.begin > covered)
      fail(path, "gap in the tensor data: no tensor covers bytes " + offsets_str(covered, e.begin) +
                     " (before tensor '" + e.tensor.name + "')");
    covered = e.end;
  }
  if (covered < buffer)
    fail(path, std::to_string(buffer - covered) + " trailing bytes after the tensor data (" +
                   "tensors end at byte " + std::to_string(covered) + " of " +
                   std::to_string(buffer) + ")");

  result.tensors.reserve(entries.size());
  for (Entry& e : entries) {
    e.tensor.data.resize((e.end - e.begin) / sizeof(float));
    if (!in.read(reinterpret_cast<char*>(e.tensor.data.data()), std::streamsize(e.end - e.begin)))
      fail(path, "read error in the data of tensor '" + e.tensor.name + "'");
    result.tensors.push_back(std::move(e.tensor));
  }
  return result;
}

std::string sha256_hex(const std::string& bytes) {
  Sha256 h;
  h.update(reinterpret_cast<const unsigned char*>(bytes.data()), bytes.size());
  return h.hex();
}

std::string sha256_file_hex(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) fail(path, "is a directory, not a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open for reading");
  Sha256 h;
  std::vector<char> buf(1 << 16);
  for (;;) {
    in.read(buf.data(), std::streamsize(buf.size()));
    const std::streamsize got = in.gcount();
    if (got > 0) h.update(reinterpret_cast<const unsigned char*>(buf.data()), size_t(got));
    if (in.eof()) break;
    if (!in) fail(path, "read error");
  }
  return h.hex();
}

}  // namespace batchnav
