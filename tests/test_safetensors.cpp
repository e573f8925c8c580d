// learners/safetensors.hpp: bit-exact round trips, the on-disk layout, metadata escaping, reading
// layouts other writers produce, every rejection path, and SHA-256 against the FIPS 180-4 / NIST
// vectors.
#include <gtest/gtest.h>
#include <unistd.h>

#include <bit>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <string>
#include <vector>

#include "learners/safetensors.hpp"

using namespace batchnav;
namespace fs = std::filesystem;

namespace {

std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), std::streamsize(bytes.size()));
  ASSERT_TRUE(bool(out)) << path;
}

// A file from a header text and raw tensor bytes, as another writer might produce it.
std::string craft(const std::string& header, const std::string& data) {
  std::string out;
  for (int i = 0; i < 8; ++i) out += char((uint64_t(header.size()) >> (8 * i)) & 0xFF);
  return out + header + data;
}

std::string float_bytes(const std::vector<float>& v) {
  std::string s(v.size() * sizeof(float), '\0');
  if (!v.empty()) std::memcpy(s.data(), v.data(), s.size());
  return s;
}

uint64_t header_length(const std::string& file) {
  uint64_t n = 0;
  for (int i = 7; i >= 0; --i) n = (n << 8) | static_cast<unsigned char>(file[i]);
  return n;
}

bool contains(const std::string& s, const std::string& sub) {
  return s.find(sub) != std::string::npos;
}

// The CheckpointError message of loading path, or "(no error)". Any other exception fails.
std::string load_error(const std::string& path) {
  try {
    load_safetensors(path);
  } catch (const CheckpointError& e) {
    return e.what();
  }
  return "(no error)";
}

std::string save_error(const std::string& path, const TensorFile& f) {
  try {
    save_safetensors(path, f);
  } catch (const CheckpointError& e) {
    return e.what();
  }
  return "(no error)";
}

float from_bits(uint32_t u) {
  return std::bit_cast<float>(u);
}

TensorFile sample() {
  TensorFile f;
  f.tensors.push_back({"actor.l0.w", {2, 3}, {1.0f, -2.5f, 3.25f, 0.0f, 1e-30f, 7.0f}});
  f.tensors.push_back({"actor.l0.b", {2}, {0.5f, -0.5f}});
  f.metadata["format"] = "batchnav";
  return f;
}

class SafetensorsTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::path(::testing::TempDir()) /
           ("batchnav_safetensors_" + std::to_string(::getpid()) + "_" + info->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  std::string file(const std::string& name) const { return (dir_ / name).string(); }

  // Writes a crafted file and returns the load error message, which must name the file.
  std::string crafted_error(const std::string& header, const std::string& data) {
    const std::string p = file("crafted.safetensors");
    write_bytes(p, craft(header, data));
    const std::string msg = load_error(p);
    EXPECT_TRUE(contains(msg, p)) << msg;
    return msg;
  }

  fs::path dir_;
};

// ---------------------------------------------------------------------------------------------
// Round trips and layout.

TEST_F(SafetensorsTest, RoundTripIsBitExact) {
  TensorFile f;
  f.tensors.push_back({"specials",
                       {3, 3},
                       {from_bits(0x7fc12345u),  // quiet NaN with a payload
                        from_bits(0x7f800001u),  // signalling NaN
                        from_bits(0xffc00000u),  // negative NaN
                        -0.0f, 0.0f, std::numeric_limits<float>::infinity(),
                        -std::numeric_limits<float>::infinity(),
                        from_bits(0x00000001u),  // smallest subnormal
                        std::numeric_limits<float>::max()}});
  f.tensors.push_back({"scalar", {}, {3.5f}});
  f.tensors.push_back({"empty", {0}, {}});
  f.tensors.push_back({"empty.3d", {3, 0, 2}, {}});
  NamedTensor big{"big", {64, 33}, {}};
  uint32_t x = 12345;
  for (int i = 0; i < 64 * 33; ++i) {
    x = x * 1664525u + 1013904223u;
    big.data.push_back(from_bits(x));  // every bit pattern class, NaNs included
  }
  f.tensors.push_back(big);
  f.tensors.push_back({"last", {1, 1, 1, 1}, {-1.0f}});

  const std::string p = file("model.safetensors");
  save_safetensors(p, f);
  const TensorFile g = load_safetensors(p);
  EXPECT_EQ(g.path, p);
  EXPECT_TRUE(g.metadata.empty());
  ASSERT_EQ(g.tensors.size(), f.tensors.size());
  for (size_t i = 0; i < f.tensors.size(); ++i) {
    const NamedTensor &a = f.tensors[i], &b = g.tensors[i];
    EXPECT_EQ(a.name, b.name);
    EXPECT_EQ(a.shape, b.shape) << a.name;
    ASSERT_EQ(a.data.size(), b.data.size()) << a.name;
    for (size_t k = 0; k < a.data.size(); ++k)
      ASSERT_EQ(std::bit_cast<uint32_t>(a.data[k]), std::bit_cast<uint32_t>(b.data[k]))
          << a.name << "[" << k << "]";
  }
  // Saving what was loaded gives the same bytes.
  const std::string p2 = file("again.safetensors");
  save_safetensors(p2, g);
  EXPECT_TRUE(read_bytes(p) == read_bytes(p2));
}

TEST_F(SafetensorsTest, EmptyFileRoundTrips) {
  const std::string p = file("empty.safetensors");
  save_safetensors(p, TensorFile{});
  const std::string bytes = read_bytes(p);
  EXPECT_EQ(bytes.size(), 16u);
  EXPECT_EQ(bytes.substr(8), "{}      ");
  const TensorFile g = load_safetensors(p);
  EXPECT_TRUE(g.tensors.empty());
  EXPECT_TRUE(g.metadata.empty());
}

TEST_F(SafetensorsTest, LayoutIsAlignedAndContiguous) {
  // Names of every length mod 8 move the header end through every alignment.
  for (int len = 1; len <= 17; ++len) {
    TensorFile f;
    f.tensors.push_back({std::string(size_t(len), 'n'), {2, 3}, std::vector<float>(6, 1.0f)});
    f.tensors.push_back({"b", {5}, std::vector<float>(5, 2.0f)});
    f.tensors.push_back({"z", {0}, {}});
    f.tensors.push_back({"c", {}, {3.0f}});
    const std::string p = file("aligned.safetensors");
    save_safetensors(p, f);
    const std::string bytes = read_bytes(p);
    const uint64_t n = header_length(bytes);
    EXPECT_EQ((8 + n) % 8, 0u) << len;
    EXPECT_EQ(bytes.size(), 8 + n + (6 + 5 + 0 + 1) * 4) << len;
    const std::string header = bytes.substr(8, n);
    EXPECT_EQ(header.front(), '{');
    const size_t close = header.find_last_of('}');
    EXPECT_EQ(header.find_first_not_of(' ', close + 1), std::string::npos) << "padding is spaces";
    EXPECT_LT(header.size() - close - 1, 8u);
    EXPECT_TRUE(contains(header, "\"dtype\":\"F32\",\"shape\":[2,3],\"data_offsets\":[0,24]"));
    EXPECT_TRUE(
        contains(header, "\"b\":{\"dtype\":\"F32\",\"shape\":[5],\"data_offsets\":[24,44]"));
    EXPECT_TRUE(
        contains(header, "\"z\":{\"dtype\":\"F32\",\"shape\":[0],\"data_offsets\":[44,44]"));
    EXPECT_TRUE(contains(header, "\"c\":{\"dtype\":\"F32\",\"shape\":[],\"data_offsets\":[44,48]"));
    // The tensor bytes are the floats as they are in memory (little-endian).
    EXPECT_EQ(bytes.substr(8 + n + 24, 20), float_bytes(std::vector<float>(5, 2.0f)));
  }
}

TEST_F(SafetensorsTest, HeaderIsCompactJsonInWriteOrder) {
  // Metadata first, then the tensors in the order given, each entry's fields in the order
  // dtype, shape, data_offsets, no whitespace, spaces up to the 8-byte boundary.
  const std::string p = file("header.safetensors");
  save_safetensors(p, sample());
  const std::string bytes = read_bytes(p);
  const std::string header =
      "{\"__metadata__\":{\"format\":\"batchnav\"},"
      "\"actor.l0.w\":{\"dtype\":\"F32\",\"shape\":[2,3],\"data_offsets\":[0,24]},"
      "\"actor.l0.b\":{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[24,32]}} ";
  ASSERT_EQ(header.size(), 168u);
  EXPECT_EQ(header_length(bytes), 168u);
  EXPECT_EQ(bytes.substr(8, 168), header);
  EXPECT_EQ(bytes.substr(8 + 168),
            float_bytes({1.0f, -2.5f, 3.25f, 0.0f, 1e-30f, 7.0f}) + float_bytes({0.5f, -0.5f}));
}

TEST_F(SafetensorsTest, MetadataRoundTripsWithSpecialCharacters) {
  TensorFile f = sample();
  f.metadata.clear();
  f.metadata["quote\"and\\backslash"] = "say \"hi\" \\ / done";
  f.metadata["controls"] = std::string("nl\n tab\t cr\r bs\b ff\f nul") + '\0' + "\x01\x1f\x7f end";
  f.metadata["utf8"] = "caf\xc3\xa9 \xe6\x97\xa5\xe6\x9c\xac \xf0\x9f\x9a\x80";  // café 日本 🚀
  f.metadata["empty"] = "";
  f.metadata["json-like"] = "{\"a\": [1, 2.5e3], \"b\": null}";
  f.metadata["config"] = "reward.arrive=150\nsensor.noise=0.01\n";
  const std::string p = file("meta.safetensors");
  save_safetensors(p, f);
  const TensorFile g = load_safetensors(p);
  EXPECT_EQ(g.metadata, f.metadata);
  // The header holds no raw control characters: they are escaped.
  const std::string bytes = read_bytes(p);
  const std::string header = bytes.substr(8, header_length(bytes));
  for (const char c : header) EXPECT_GE(static_cast<unsigned char>(c), 0x20u);
  EXPECT_TRUE(contains(header, "\\u0000\\u0001\\u001f"));
  EXPECT_TRUE(contains(header, "\"__metadata__\":{"));
}

TEST_F(SafetensorsTest, ReadsLayoutsOtherWritersProduce) {
  // Header keys in an order other than the data order, whitespace, escapes, metadata last, no
  // alignment padding: tensors come back in data order.
  const std::string header =
      " {\n  \"b\\u00e9ta\" : {\"shape\": [2], \"dtype\": \"F32\", \"data_offsets\": [4, 12]},\r\n"
      "  \"a\\/x\\ud83d\\ude80\": {\"data_offsets\": [0, 4], \"dtype\": \"F32\", \"shape\": []},\n"
      "  \"zero\": {\"dtype\": \"F32\", \"shape\": [0, 5], \"data_offsets\": [12, 12]},\n"
      "  \"__metadata__\": {\"k\\n\": \"v\\t\\\"\\\\\", \"x\": \"\\u65e5\"}\t}\n";
  const std::string p = file("foreign.safetensors");
  write_bytes(p, craft(header, float_bytes({1.5f, 2.5f, -3.5f})));
  const TensorFile g = load_safetensors(p);
  ASSERT_EQ(g.tensors.size(), 3u);
  EXPECT_EQ(g.tensors[0].name, "a/x\xf0\x9f\x9a\x80");
  EXPECT_EQ(g.tensors[0].shape, std::vector<int64_t>{});
  EXPECT_EQ(g.tensors[0].data, std::vector<float>{1.5f});
  EXPECT_EQ(g.tensors[1].name, "b\xc3\xa9ta");
  EXPECT_EQ(g.tensors[1].data, (std::vector<float>{2.5f, -3.5f}));
  EXPECT_EQ(g.tensors[2].name, "zero");
  EXPECT_EQ(g.tensors[2].shape, (std::vector<int64_t>{0, 5}));
  EXPECT_TRUE(g.tensors[2].data.empty());
  EXPECT_EQ(g.metadata.at("k\n"), "v\t\"\\");
  EXPECT_EQ(g.metadata.at("x"), "\xe6\x97\xa5");
}

TEST_F(SafetensorsTest, FindAndAt) {
  const std::string p = file("find.safetensors");
  save_safetensors(p, sample());
  const TensorFile g = load_safetensors(p);
  ASSERT_NE(g.find("actor.l0.b"), nullptr);
  EXPECT_EQ(g.find("actor.l0.b")->data, (std::vector<float>{0.5f, -0.5f}));
  EXPECT_EQ(g.find("critic.l0.w"), nullptr);
  EXPECT_EQ(&g.at("actor.l0.w"), &g.tensors[0]);
  try {
    g.at("critic.l0.w");
    FAIL() << "no exception";
  } catch (const CheckpointError& e) {
    const std::string msg = e.what();
    EXPECT_TRUE(contains(msg, p)) << msg;
    EXPECT_TRUE(contains(msg, "critic.l0.w")) << msg;
    EXPECT_TRUE(contains(msg, "actor.l0.w, actor.l0.b")) << msg;
  }
}

TEST_F(SafetensorsTest, SaveRejectsBadInputAndLeavesTheOldFile) {
  const std::string p = file("keep.safetensors");
  save_safetensors(p, sample());
  const std::string before = read_bytes(p);
  const auto bad = [&](TensorFile f, const std::string& expect) {
    const std::string msg = save_error(p, f);
    EXPECT_TRUE(contains(msg, p)) << msg;
    EXPECT_TRUE(contains(msg, expect)) << msg;
  };
  TensorFile f = sample();
  f.tensors[0].data.pop_back();
  bad(f, "shape [2, 3] has 6 elements but data has 5 floats");
  f = sample();
  f.tensors[1].name = "actor.l0.w";
  bad(f, "duplicate tensor name 'actor.l0.w'");
  f = sample();
  f.tensors[1].name = "";
  bad(f, "empty name");
  f = sample();
  f.tensors[1].name = "__metadata__";
  bad(f, "reserved");
  f = sample();
  f.tensors[1].name = "__x";
  bad(f, "reserved");
  f = sample();
  f.tensors[1].shape = {-1, -2};
  f.tensors[1].data = {1, 2};
  bad(f, "bad shape [-1, -2]");
  f = sample();
  f.metadata["k"] = "\xff\xfe";
  bad(f, "not valid UTF-8");
  f = sample();
  f.tensors[0].name = "bad\xc0\x80";  // overlong NUL
  bad(f, "not valid UTF-8");
  EXPECT_EQ(read_bytes(p), before);
  // Nothing but the file itself is left in the directory (no temporaries).
  size_t entries = 0;
  for (const auto& e : fs::directory_iterator(dir_)) entries += (e.path() == p) ? 0 : 1;
  EXPECT_EQ(entries, 0u);
  // An unwritable path is a CheckpointError too.
  const std::string msg = save_error(file("no/such/dir/x.safetensors"), sample());
  EXPECT_TRUE(contains(msg, "no/such/dir/x.safetensors")) << msg;
}

TEST_F(SafetensorsTest, SaveReplacesAnExistingFile) {
  const std::string p = file("replace.safetensors");
  save_safetensors(p, sample());
  TensorFile f;
  f.tensors.push_back({"only", {1}, {42.0f}});
  save_safetensors(p, f);
  const TensorFile g = load_safetensors(p);
  ASSERT_EQ(g.tensors.size(), 1u);
  EXPECT_EQ(g.at("only").data[0], 42.0f);
  EXPECT_TRUE(g.metadata.empty());
}

// ---------------------------------------------------------------------------------------------
// Rejections.

TEST_F(SafetensorsTest, RejectsTruncatedFiles) {
  const std::string good = file("good.safetensors");
  save_safetensors(good, sample());
  const std::string bytes = read_bytes(good);
  const size_t n = header_length(bytes);
  const size_t cuts[] = {0,
                         1,
                         5,
                         7,  // inside the length
                         8,
                         9,
                         8 + n / 2,
                         8 + n - 1,  // inside the header
                         8 + n,
                         8 + n + 1,
                         8 + n + 23,  // inside the data
                         bytes.size() - 1};
  for (const size_t cut : cuts) {
    const std::string p = file("cut" + std::to_string(cut) + ".safetensors");
    write_bytes(p, bytes.substr(0, cut));
    const std::string msg = load_error(p);
    EXPECT_TRUE(contains(msg, p)) << msg;
    EXPECT_TRUE(contains(msg, "truncated")) << "cut at " << cut << ": " << msg;
  }
  write_bytes(file("d.safetensors"), bytes.substr(0, bytes.size() - 3));
  EXPECT_TRUE(contains(load_error(file("d.safetensors")),
                       "truncated: header says 32 bytes of tensors, file has 29"))
      << load_error(file("d.safetensors"));
}

TEST_F(SafetensorsTest, RejectsCorruptHeaderBytes) {
  const std::string good = file("good.safetensors");
  save_safetensors(good, sample());
  const std::string bytes = read_bytes(good);
  const size_t n = header_length(bytes);

  // A flipped byte that breaks the JSON syntax.
  std::string bad = bytes;
  const size_t colon = bad.find(':', 8);
  bad[colon] = ';';
  const std::string p = file("flipped.safetensors");
  write_bytes(p, bad);
  const std::string msg = load_error(p);
  EXPECT_TRUE(contains(msg, p + ": header is not valid JSON at byte " + std::to_string(colon - 8) +
                                " of the header: "))
      << msg;
  EXPECT_TRUE(contains(msg, "expected ':'")) << msg;

  // Every header byte replaced by each of a few values: a CheckpointError or a valid file,
  // never a crash or another exception.
  int errors = 0;
  for (size_t i = 8; i < 8 + n; ++i) {
    for (const char c : {'x', '"', '}', ']', '\\', '1', '-', ' ', '\0', '\xff', '\x80'}) {
      std::string b = bytes;
      if (b[i] == c) continue;
      b[i] = c;
      write_bytes(p, b);
      try {
        load_safetensors(p);
      } catch (const CheckpointError& e) {
        ++errors;
        EXPECT_TRUE(contains(e.what(), p)) << e.what();
      }
    }
  }
  EXPECT_GT(errors, 0);
}

TEST_F(SafetensorsTest, RejectsMalformedHeaders) {
  const std::string four = float_bytes({1.0f});
  const std::string w = "\"w\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[0,4]}";
  const auto nested = [](int levels) {  // {"a":{"a":...1...}}
    std::string s;
    for (int i = 0; i < levels; ++i) s += "{\"a\":";
    return s + "1" + std::string(size_t(levels), '}');
  };
  const auto at = [](size_t byte) {
    return "header is not valid JSON at byte " + std::to_string(byte) + " of the header: ";
  };
  // Syntax errors give the offset of the offending byte (counted by hand here) and the JSON
  // parser's description of the problem.
  const struct {
    std::string header, data, expect, detail;
  } cases[] = {
      {"[]", "", "header is an array, not a JSON object", ""},
      {"\"x\"", "", "header is a string, not a JSON object", ""},
      {"12", "", "header is a number, not a JSON object", ""},
      {"null", "", "header is null, not a JSON object", ""},
      {"{}x", "", at(2), "expected end of input"},
      {"{" + w + ",}", four, at(w.size() + 2), "expected string literal"},
      {"{" + w, four, at(w.size() + 1), "unexpected end of input"},
      {"{\"w\":{\"dtype\":\"F32\",\"shape\":[1.0],\"data_offsets\":[0,4]}}", four,
       "tensor 'w': shape dimension must be an integer below 2^64, not 1.0", ""},
      {"{\"w\":{\"dtype\":\"F32\",\"shape\":[1e0],\"data_offsets\":[0,4]}}", four,
       "tensor 'w': shape dimension must be an integer below 2^64, not 1.0", ""},
      {"{\"w\":{\"dtype\":\"F32\",\"shape\":[01],\"data_offsets\":[0,4]}}", four, at(30),
       "unexpected number literal"},
      {"{\"w\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[0,99999999999999999999]}}", four,
       "tensor 'w': data_offsets must be an integer below 2^64, not 1e+20", ""},
      {"{\"w\":{\"dtype\":\"F32,\"shape\":[1]}}", four, at(20), "expected '}'"},
      {"{\"w\" {}}", "", at(5), "expected ':'"},
      {"{\"a\\q\":1}", "", at(4), "forbidden character after backslash"},
      {"{\"a\\ud800\":1}", "", at(9),
       "surrogate U+D800..U+DBFF must be followed by U+DC00..U+DFFF"},
      {"{\"a\\udc00\":1}", "", at(8), "surrogate U+DC00..U+DFFF must follow U+D800..U+DBFF"},
      {"{\"a\\u12g4\":1}", "", at(7), "must be followed by 4 hex digits"},
      {"{\"a\nb\":1}", "", at(3), "control character U+000A (LF) must be escaped"},
      {"{\"a\xc3(\":1}", "", at(4), "ill-formed UTF-8 byte"},
      {"{\"a\xc0\x80\":1}", "", at(3), "ill-formed UTF-8 byte"},          // overlong NUL
      {"{\"a\xed\xa0\x80\":1}", "", at(4), "ill-formed UTF-8 byte"},      // UTF-8 surrogate
      {"{\"a\xf4\x90\x80\x80\":1}", "", at(4), "ill-formed UTF-8 byte"},  // past U+10FFFF
      {"{\"a\xff\":1}", "", at(3), "ill-formed UTF-8 byte"},
      {"{\"abc", "", at(5), "missing closing quote"},
      {"{} // comment", "", at(3), "invalid literal"},
      {"\xEF\xBB\xBF{}", "", "header is not valid JSON: it starts with a UTF-8 byte order mark",
       ""},
      {std::string(100, '[') + std::string(100, ']'), "", "nested too deeply", ""},
      {"{\"x\":" + nested(32) + "}", "", "nested too deeply (more than 32 levels)", ""},
      {"{\"x\":" + nested(31) + "}", "", "tensor 'x': unexpected field 'a'", ""},  // 32 levels
      {"{" + w + "," + w + "}", four, "header has a duplicate key 'w'", ""},
      {"{\"w\":{\"dtype\":\"F32\",\"shape\":[1],\"dtype\":\"F32\",\"data_offsets\":[0,4]}}", four,
       "header has a duplicate key 'dtype' in the entry of 'w'", ""},
      {"{\"__metadata__\":{\"a\":\"1\",\"b\":\"2\",\"a\":\"3\"}}", "",
       "header has a duplicate key 'a' in the entry of '__metadata__'", ""},
      {"{\"w\":tru}", "", at(8), "invalid literal"},
      {"{\"w\":NaN}", "", at(5), "invalid literal"},
      {"", "", "header is empty", ""},
  };
  for (const auto& c : cases) {
    const std::string p = file("crafted.safetensors");
    write_bytes(p, craft(c.header, c.data));
    const std::string msg = load_error(p);
    ASSERT_TRUE(msg.starts_with(p + ": ")) << msg;
    EXPECT_TRUE(contains(msg, c.expect)) << "header " << c.header << "\n  -> " << msg;
    EXPECT_TRUE(contains(msg, c.detail)) << "header " << c.header << "\n  -> " << msg;
    // Bytes of the header quoted in a message are ASCII (malformed UTF-8 is written as \xNN).
    for (const char ch : msg.substr(p.size()))
      EXPECT_LT(static_cast<unsigned char>(ch), 0x80u) << "header " << c.header << "\n  -> " << msg;
  }
  // The message quotes the bytes it read up to the problem.
  const std::string msg = crafted_error("{\"a\xc3(\":1}", "");
  EXPECT_TRUE(contains(msg, "last read: '\"a\\xc3('")) << msg;
  // -0 is an integer (0).
  const std::string p = file("minus0.safetensors");
  write_bytes(p, craft("{\"w\":{\"dtype\":\"F32\",\"shape\":[1],\"data_offsets\":[-0,4]}}", four));
  EXPECT_EQ(load_safetensors(p).at("w").data, std::vector<float>{1.0f});
}

TEST_F(SafetensorsTest, RejectsWrongDtypeAndFields) {
  const std::string f8 = float_bytes({1.0f, 2.0f});
  const auto entry = [](const std::string& body) { return "{\"w\":{" + body + "}}"; };
  const struct {
    std::string header, expect;
  } cases[] = {
      {entry("\"dtype\":\"F64\",\"shape\":[1],\"data_offsets\":[0,8]"),
       "tensor 'w': dtype F64 is not supported (only F32)"},
      {entry("\"dtype\":\"I64\",\"shape\":[1],\"data_offsets\":[0,8]"), "dtype I64"},
      {entry("\"dtype\":32,\"shape\":[2],\"data_offsets\":[0,8]"), "dtype is a number"},
      {entry("\"shape\":[2],\"data_offsets\":[0,8]"), "tensor 'w': missing field 'dtype'"},
      {entry("\"dtype\":\"F32\",\"data_offsets\":[0,8]"), "missing field 'shape'"},
      {entry("\"dtype\":\"F32\",\"shape\":[2]"), "missing field 'data_offsets'"},
      {entry("\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,8],\"x\":1"),
       "unexpected field 'x'"},
      {entry("\"dtype\":\"F32\",\"shape\":2,\"data_offsets\":[0,8]"), "shape is a number"},
      {entry("\"dtype\":\"F32\",\"shape\":[-2],\"data_offsets\":[0,8]"), "must not be negative"},
      {entry("\"dtype\":\"F32\",\"shape\":[\"2\"],\"data_offsets\":[0,8]"),
       "shape dimension must be an integer, not a string"},
      {entry("\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,8,8]"),
       "data_offsets must be an array of two integers"},
      {entry("\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[8,0]"), "end before they begin"},
      {entry("\"dtype\":\"F32\",\"shape\":[3],\"data_offsets\":[0,8]"),
       "tensor 'w': shape [3] needs 12 bytes but data_offsets [0, 8] span 8"},
      {entry("\"dtype\":\"F32\",\"shape\":[4611686018427387904,4],\"data_offsets\":[0,8]"),
       "is too large"},
      {"{\"w\":[1]}", "tensor 'w': entry is an array, not an object"},
      {"{\"\":{\"dtype\":\"F32\",\"shape\":[2],\"data_offsets\":[0,8]}}", "empty name"},
      {"{\"__x__\":{}}", "unknown reserved key '__x__'"},
      {"{\"__metadata__\":[]}", "__metadata__ is an array, not an object"},
      {"{\"__metadata__\":{\"a\":1}}", "__metadata__ value for key 'a' is a number"},
  };
  for (const auto& c : cases) {
    const std::string msg = crafted_error(c.header, f8);
    EXPECT_TRUE(contains(msg, c.expect)) << "header " << c.header << "\n  -> " << msg;
  }
}

TEST_F(SafetensorsTest, RejectsBadOffsets) {
  const std::string data = float_bytes({1.0f, 2.0f, 3.0f, 4.0f});  // 16 bytes
  const auto t = [](const std::string& name, int count, int begin, int end) {
    return "\"" + name + "\":{\"dtype\":\"F32\",\"shape\":[" + std::to_string(count) +
           "],\"data_offsets\":[" + std::to_string(begin) + "," + std::to_string(end) + "]}";
  };
  const struct {
    std::string header, expect;
  } cases[] = {
      {"{" + t("w", 2, 100, 108) + "}",
       "truncated: header says 108 bytes of tensors, file has 16 (tensor 'w' has data_offsets "
       "[100, 108])"},
      {"{" + t("a", 2, 0, 8) + "," + t("b", 4, 8, 24) + "}", "header says 24 bytes"},
      {"{" + t("a", 2, 0, 8) + "," + t("b", 2, 4, 12) + "," + t("c", 1, 12, 16) + "}",
       "tensor 'b' data_offsets [4, 12] overlap tensor 'a' [0, 8]"},
      {"{" + t("a", 2, 0, 8) + "," + t("b", 1, 12, 16) + "}",
       "gap in the tensor data: no tensor covers bytes [8, 12] (before tensor 'b')"},
      {"{" + t("a", 2, 8, 16) + "}", "no tensor covers bytes [0, 8]"},
      {"{" + t("a", 2, 0, 8) + "}", "8 trailing bytes after the tensor data"},
      {"{}", "16 trailing bytes"},
  };
  for (const auto& c : cases) {
    const std::string msg = crafted_error(c.header, data);
    EXPECT_TRUE(contains(msg, c.expect)) << "header " << c.header << "\n  -> " << msg;
  }
  // The same tensors tiling the buffer load fine, in data order.
  const std::string p = file("ok.safetensors");
  write_bytes(p, craft("{" + t("b", 2, 8, 16) + "," + t("a", 2, 0, 8) + "}", data));
  const TensorFile g = load_safetensors(p);
  ASSERT_EQ(g.tensors.size(), 2u);
  EXPECT_EQ(g.tensors[0].name, "a");
  EXPECT_EQ(g.tensors[1].data, (std::vector<float>{3.0f, 4.0f}));
}

TEST_F(SafetensorsTest, RejectsTrailingGarbage) {
  const std::string p = file("trailing.safetensors");
  save_safetensors(p, sample());
  write_bytes(p, read_bytes(p) + "garbage");
  const std::string msg = load_error(p);
  EXPECT_TRUE(contains(msg, p + ": 7 trailing bytes after the tensor data")) << msg;
}

TEST_F(SafetensorsTest, RejectsImplausibleHeaderLength) {
  const std::string p = file("huge.safetensors");
  write_bytes(p, std::string(8, '\xff') + "{}      ");
  EXPECT_TRUE(contains(load_error(p), "truncated: header length says 18446744073709551615 bytes"))
      << load_error(p);
  // A header length just over the limit, in a sparse file that long.
  std::string len;
  for (int i = 0; i < 8; ++i) len += char((uint64_t(100'000'001) >> (8 * i)) & 0xFF);
  write_bytes(p, len);
  fs::resize_file(p, 8 + 100'000'001);
  EXPECT_TRUE(contains(load_error(p), "exceeds the limit")) << load_error(p);
}

TEST_F(SafetensorsTest, RejectsMissingFileAndDirectory) {
  const std::string p = file("nope.safetensors");
  const std::string msg = load_error(p);
  EXPECT_EQ(msg, p + ": cannot open for reading");
  EXPECT_TRUE(contains(load_error(dir_.string()), "is a directory")) << load_error(dir_.string());
}

// ---------------------------------------------------------------------------------------------
// SHA-256.

TEST(Sha256Test, KnownVectors) {
  EXPECT_EQ(sha256_hex(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  EXPECT_EQ(sha256_hex("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(sha256_hex("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"),
            "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
  // NIST's 896-bit message (the SHA-512 example input, its SHA-256 from sha256sum).
  EXPECT_EQ(
      sha256_hex("abcdefghbcdefghicdefghijdefghijkefghijklfghijklmghijklmnhijklmnoijklmnopjklmno"
                 "pqklmnopqrlmnopqrsmnopqrstnopqrstu"),
      "cf5b16a778af8380036ce59e7b0492370b249b11e8f07a51afac45037afee9d1");
  // `head -c 1000000 /dev/zero | tr '\0' a | sha256sum` (also the FIPS 180-2 vector).
  EXPECT_EQ(sha256_hex(std::string(1'000'000, 'a')),
            "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  // Bytes outside ASCII and NULs are hashed as they are: `printf '\0\377a' | sha256sum`.
  EXPECT_EQ(sha256_hex(std::string("\0\xff"
                                   "a",
                                   3)),
            "da8509555ad27dac0593c6952d947eff96058cb6e81376f852f54ef9caf7e652");
}

TEST(Sha256Test, PaddingBoundaries) {
  // Lengths around the 55/56-byte padding split and the block size, from sha256sum.
  const struct {
    size_t n;
    const char* hex;
  } cases[] = {
      {55, "9f4390f8d30c2dd92ec9f095b65e2b9ae9b0a925a5258e241c9f1e910f734318"},
      {56, "b35439a4ac6f0948b6d6f9e3c6af0f5f590ce20f1bde7090ef7970686ec6738a"},
      {63, "7d3e74a05d7db15bce4ad9ec0658ea98e3f06eeecf16b4c6fff2da457ddc2f34"},
      {64, "ffe054fe7ae0cb6dc65c3af9b61d5209f439851db43d0ba5997337df154668eb"},
      {65, "635361c48bb9eab14198e76ea8ab7f1a41685d6ad62aa9146d301d4f17eb0ae0"},
      {119, "31eba51c313a5c08226adf18d4a359cfdfd8d2e816b13f4af952f7ea6584dcfb"},
      {120, "2f3d335432c70b580af0e8e1b3674a7c020d683aa5f73aaaedfdc55af904c21c"},
  };
  for (const auto& c : cases) EXPECT_EQ(sha256_hex(std::string(c.n, 'a')), c.hex) << c.n;
}

TEST(Sha256Test, FileMatchesBytes) {
  const fs::path dir =
      fs::path(::testing::TempDir()) / ("batchnav_sha256_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::string p = (dir / "blob.bin").string();
  // Longer than the reader's 64 KiB chunk, and not a multiple of it or of 64.
  std::string blob;
  uint32_t x = 7;
  for (int i = 0; i < 200'003; ++i) {
    x = x * 1664525u + 1013904223u;
    blob += char(x >> 24);
  }
  for (const size_t n : {size_t(0), size_t(1), size_t(65536), blob.size()}) {
    write_bytes(p, blob.substr(0, n));
    EXPECT_EQ(sha256_file_hex(p), sha256_hex(blob.substr(0, n))) << n;
  }
  write_bytes(p, std::string(1'000'000, 'a'));
  EXPECT_EQ(sha256_file_hex(p), "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
  try {
    sha256_file_hex((dir / "missing.bin").string());
    FAIL() << "no exception";
  } catch (const CheckpointError& e) {
    EXPECT_TRUE(contains(e.what(), "missing.bin")) << e.what();
  }
  EXPECT_THROW(sha256_file_hex(dir.string()), CheckpointError);
  fs::remove_all(dir);
}

}  // namespace
