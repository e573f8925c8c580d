#include "learners/safetensors.hpp"

#include <openssl/err.h>
#include <openssl/evp.h>

#include <algorithm>
#include <bit>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <utility>

#include "core/atomic_file.hpp"

namespace batchnav {

static_assert(std::numeric_limits<float>::is_iec559 && sizeof(float) == 4);
static_assert(std::endian::native == std::endian::little,
              "safetensors I/O copies float bytes as they are: it needs a little-endian host");

namespace {

using Json = nlohmann::json;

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

// nlohmann's message without its "[json.exception.parse_error.101] parse error at line 1,
// column 5: " prefix (the caller gives the byte offset), and with bytes outside ASCII (the
// "last read" excerpt may hold malformed UTF-8) written as \xNN.
std::string library_message(const Json::exception& e) {
  std::string s = e.what();
  if (const size_t id_end = s.find("] "); s.starts_with("[json.exception.") && id_end != s.npos)
    s.erase(0, id_end + 2);
  if (s.starts_with("parse error"))
    if (const size_t colon = s.find(": "); colon != s.npos) s.erase(0, colon + 2);
  std::string out;
  for (const char c : s) {
    const auto u = static_cast<unsigned char>(c);
    if (u < 0x80) {
      out += c;
    } else {
      static const char* kHex = "0123456789abcdef";
      out += "\\x";
      out += kHex[u >> 4];
      out += kHex[u & 0xF];
    }
  }
  return out;
}

// "a string", "an object", ... for messages.
std::string kind_name(const Json& v) {
  if (v.is_null()) return "null";
  if (v.is_object() || v.is_array()) return std::string("an ") + v.type_name();
  return std::string("a ") + v.type_name();
}

// Parses the header with nlohmann-json, which checks the syntax and that every string is
// well-formed UTF-8 (no overlong forms, no surrogates). The callback adds what the JSON grammar
// allows and a safetensors header must not have: duplicate object keys and deep nesting. `order`
// gets the top-level keys in document order (Json objects iterate sorted by key).
Json parse_header(const std::string& path, const std::string& text,
                  std::vector<std::string>& order) {
  if (text.starts_with("\xEF\xBB\xBF"))  // nlohmann skips a byte order mark; JSON has none
    fail(path, "header is not valid JSON: it starts with a UTF-8 byte order mark");
  std::vector<std::set<std::string>> keys;  // the keys of each object being parsed
  const Json::parser_callback_t check = [&](int depth, Json::parse_event_t event, Json& parsed) {
    switch (event) {
      case Json::parse_event_t::object_start:
        keys.emplace_back();
        [[fallthrough]];
      case Json::parse_event_t::array_start:
        if (depth >= kMaxJsonDepth)  // depth 0 is the header object
          fail(path, "header is nested too deeply (more than " + std::to_string(kMaxJsonDepth) +
                         " levels)");
        break;
      case Json::parse_event_t::object_end:
        keys.pop_back();
        break;
      case Json::parse_event_t::key: {
        const auto& key = parsed.get_ref<const std::string&>();
        if (!keys.back().insert(key).second)
          fail(path, "header has a duplicate key '" + key + "'" +
                         (depth > 1 && !order.empty() ? " in the entry of '" + order.back() + "'"
                                                      : std::string()));
        if (depth == 1) order.push_back(key);
        break;
      }
      default:
        break;
    }
    return true;
  };
  try {
    return Json::parse(text, check);
  } catch (const Json::parse_error& e) {
    fail(path, "header is not valid JSON at byte " + std::to_string(e.byte - 1) +
                   " of the header: " + library_message(e));
  }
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

// A non-negative JSON integer, or a CheckpointError naming what it is. nlohmann reads numbers
// with a fraction or an exponent, and integers beyond 64 bits, as floating point.
uint64_t to_unsigned(const std::string& path, const std::string& what, const Json& v) {
  if (v.is_number_unsigned()) return v.get<uint64_t>();
  if (v.is_number_integer()) {
    if (v.get<int64_t>() < 0) fail(path, what + " must not be negative");
    return 0;  // -0
  }
  if (v.is_number_float()) fail(path, what + " must be an integer below 2^64, not " + v.dump());
  fail(path, what + " must be an integer, not " + kind_name(v));
}

void put_le64(std::string& out, uint64_t v) {
  for (int i = 0; i < 8; ++i) out += char((v >> (8 * i)) & 0xFF);
}

// SHA-256 through OpenSSL's EVP interface. Every call is checked: a failure is a
// CheckpointError that starts with `where` (a path, or "SHA-256"), never a wrong digest.
class Sha256 {
 public:
  explicit Sha256(std::string where)
      : where_(std::move(where)), ctx_(EVP_MD_CTX_new(), EVP_MD_CTX_free) {
    if (!ctx_) error("EVP_MD_CTX_new");
    if (EVP_DigestInit_ex(ctx_.get(), EVP_sha256(), nullptr) != 1) error("EVP_DigestInit_ex");
  }

  void update(const void* p, size_t n) {
    if (EVP_DigestUpdate(ctx_.get(), p, n) != 1) error("EVP_DigestUpdate");
  }

  std::string hex() {
    unsigned char md[EVP_MAX_MD_SIZE];
    unsigned int len = 0;
    if (EVP_DigestFinal_ex(ctx_.get(), md, &len) != 1) error("EVP_DigestFinal_ex");
    if (len != 32)
      fail(where_, "SHA-256 (OpenSSL) gave a digest of " + std::to_string(len) + " bytes, not 32");
    static const char* kHex = "0123456789abcdef";
    std::string out;
    for (unsigned int i = 0; i < len; ++i) {
      out += kHex[md[i] >> 4];
      out += kHex[md[i] & 0xF];
    }
    return out;
  }

 private:
  [[noreturn]] void error(const char* call) {
    std::string msg = std::string("SHA-256 (OpenSSL): ") + call + " failed";
    if (const unsigned long code = ERR_get_error()) {
      char text[256];
      ERR_error_string_n(code, text, sizeof text);
      msg += ": ";
      msg += text;
    }
    ERR_clear_error();
    fail(where_, msg);
  }

  std::string where_;
  std::unique_ptr<EVP_MD_CTX, decltype(&EVP_MD_CTX_free)> ctx_;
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

void save_safetensors(const std::string& path, const TensorFile& f,
                      const char* kill_before_rename) {
  // nlohmann's dump() rejects malformed UTF-8; checking each string on its own names it.
  const auto check_utf8 = [&](const std::string& s, const std::string& what) {
    try {
      (void)Json(s).dump();
    } catch (const Json::type_error& e) {
      fail(path, what + " is not valid UTF-8 (" + library_message(e) + ")");
    }
  };

  // ordered_json keeps the insertion order: metadata first, then the tensors in data order, each
  // {"dtype","shape","data_offsets"}; dump() without indent writes it compactly.
  nlohmann::ordered_json json = nlohmann::ordered_json::object();
  if (!f.metadata.empty()) {
    for (const auto& [key, value] : f.metadata) {
      check_utf8(key, "metadata key '" + key + "'");
      check_utf8(value, "metadata value for key '" + key + "'");
    }
    json["__metadata__"] = f.metadata;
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
    json[t.name] = {{"dtype", "F32"}, {"shape", t.shape}, {"data_offsets", {begin, offset}}};
  }
  std::string header;
  try {
    header = json.dump();
  } catch (const Json::exception& e) {  // not expected: every string was checked above
    fail(path, "cannot write the header: " + library_message(e));
  }
  while ((8 + header.size()) % 8 != 0) header += ' ';
  if (header.size() > kMaxHeaderBytes)
    fail(path, "header of " + std::to_string(header.size()) + " bytes exceeds the limit of " +
                   std::to_string(kMaxHeaderBytes));

  std::string prefix;
  put_le64(prefix, header.size());
  try {
    AtomicFile out(path);
    std::ostream& s = out.stream();
    s.write(prefix.data(), std::streamsize(prefix.size()));
    s.write(header.data(), std::streamsize(header.size()));
    for (const NamedTensor& t : f.tensors)
      s.write(reinterpret_cast<const char*>(t.data.data()),
              std::streamsize(t.data.size() * sizeof(float)));
    out.commit(kill_before_rename);
  } catch (const CheckpointError&) {
    throw;
  } catch (const std::exception& e) {
    throw CheckpointError(e.what());  // AtomicFile's messages start with the path
  }
}

namespace {

struct Entry {
  NamedTensor tensor;
  uint64_t begin = 0, end = 0;
};

// The 8-byte length and the header after it; `n` is set to the header length.
std::string read_header(std::ifstream& in, const std::string& path, uint64_t size, uint64_t& n) {
  if (size < 8)
    fail(path, "truncated: file has " + std::to_string(size) +
                   " bytes, fewer than the 8-byte header length");
  unsigned char len_bytes[8];
  if (!in.read(reinterpret_cast<char*>(len_bytes), 8)) fail(path, "read error");
  n = 0;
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
  return header;
}

void read_metadata(const std::string& path, const Json& v, TensorFile& result) {
  if (!v.is_object()) fail(path, "__metadata__ is " + kind_name(v) + ", not an object");
  for (const auto& [key, value] : v.items()) {
    if (!value.is_string())
      fail(path,
           "__metadata__ value for key '" + key + "' is " + kind_name(value) + ", not a string");
    result.metadata[key] = value.get<std::string>();
  }
}

// One tensor's entry {"dtype","shape","data_offsets"}, every field checked.
Entry read_entry(const std::string& path, const std::string& name, const Json& v) {
  if (name.empty()) fail(path, "a tensor has an empty name");
  if (name.rfind("__", 0) == 0)
    fail(path, "unknown reserved key '" + name + "' (only __metadata__ is allowed)");
  const std::string what = "tensor '" + name + "'";
  if (!v.is_object()) fail(path, what + ": entry is " + kind_name(v) + ", not an object");
  for (const auto& [field, ignored] : v.items())
    if (field != "dtype" && field != "shape" && field != "data_offsets")
      fail(path, what + ": unexpected field '" + field + "'");
  const auto dtype = v.find("dtype"), shape = v.find("shape"), offsets = v.find("data_offsets");
  if (dtype == v.end()) fail(path, what + ": missing field 'dtype'");
  if (shape == v.end()) fail(path, what + ": missing field 'shape'");
  if (offsets == v.end()) fail(path, what + ": missing field 'data_offsets'");
  if (!dtype->is_string()) fail(path, what + ": dtype is " + kind_name(*dtype) + ", not a string");
  if (dtype->get_ref<const std::string&>() != "F32")
    fail(path, what + ": dtype " + dtype->get<std::string>() + " is not supported (only F32)");
  if (!shape->is_array()) fail(path, what + ": shape is " + kind_name(*shape) + ", not an array");
  if (!offsets->is_array() || offsets->size() != 2)
    fail(path, what + ": data_offsets must be an array of two integers");

  Entry e;
  e.tensor.name = name;
  for (const Json& d : *shape) {
    const uint64_t dim = to_unsigned(path, what + ": shape dimension", d);
    if (dim > uint64_t(std::numeric_limits<int64_t>::max()))
      fail(path, what + ": shape dimension " + std::to_string(dim) + " is too large");
    e.tensor.shape.push_back(int64_t(dim));
  }
  uint64_t count;
  if (!element_count(e.tensor.shape, count))
    fail(path, what + ": shape " + shape_str(e.tensor.shape) + " is too large");
  e.begin = to_unsigned(path, what + ": data_offsets", (*offsets)[0]);
  e.end = to_unsigned(path, what + ": data_offsets", (*offsets)[1]);
  if (e.end < e.begin)
    fail(path, what + ": data_offsets " + offsets_str(e.begin, e.end) + " end before they begin");
  if (e.end - e.begin != count * sizeof(float))
    fail(path, what + ": shape " + shape_str(e.tensor.shape) + " needs " +
                   std::to_string(count * sizeof(float)) + " bytes but data_offsets " +
                   offsets_str(e.begin, e.end) + " span " + std::to_string(e.end - e.begin));
  return e;
}

// The tensors must tile the byte buffer exactly: in offset order, each starts where the
// previous one ended, the first at 0 and the last at the end of the file. Sorts `entries` into
// that order.
void check_tiling(const std::string& path, std::vector<Entry>& entries, uint64_t buffer) {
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
}

}  // namespace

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
  uint64_t n = 0;
  const std::string header = read_header(in, path, size, n);

  std::vector<std::string> order;  // the top-level keys in document order
  const Json root = parse_header(path, header, order);
  if (!root.is_object()) fail(path, "header is " + kind_name(root) + ", not a JSON object");
  std::vector<Entry> entries;
  TensorFile result;
  result.path = path;
  try {
    for (const std::string& name : order) {
      const Json& v = *root.find(name);
      if (name == "__metadata__")
        read_metadata(path, v, result);
      else
        entries.push_back(read_entry(path, name, v));
    }
  } catch (const Json::exception& e) {  // not expected: every type is checked before it is read
    fail(path, "header: " + library_message(e));
  }
  check_tiling(path, entries, size - 8 - n);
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
  Sha256 h("SHA-256");
  h.update(bytes.data(), bytes.size());
  return h.hex();
}

std::string sha256_file_hex(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) fail(path, "is a directory, not a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) fail(path, "cannot open for reading");
  Sha256 h(path);
  std::vector<char> buf(1 << 16);
  for (;;) {
    in.read(buf.data(), std::streamsize(buf.size()));
    const std::streamsize got = in.gcount();
    if (got > 0) h.update(buf.data(), size_t(got));
    if (in.eof()) break;
    if (!in) fail(path, "read error");
  }
  return h.hex();
}

}  // namespace batchnav
