// Checkpoint tensor files in the safetensors format (Hugging Face), so a checkpoint written here
// opens in PyTorch with `safetensors.torch.load_file` (or with json + torch.frombuffer, see
// tests/safetensors_check.py) and one trained in PyTorch can be read back.
//
// Layout: an 8-byte little-endian length N, N bytes of UTF-8 JSON, then the tensor bytes. The
// JSON maps each tensor name to {"dtype","shape","data_offsets":[begin,end]} (offsets relative
// to the start of the tensor bytes), plus an optional "__metadata__" object of strings. We write
// F32 only, tensors in the order given with contiguous offsets, and pad the header with spaces
// so the tensor bytes start 8-byte aligned.
//
// The header JSON is read and written with nlohmann-json. Reading is strict: the parser checks
// the syntax and that strings are UTF-8, and safetensors.cpp adds no duplicate keys, no byte
// order mark and at most 32 levels of nesting; then the file is checked end to end (lengths,
// fields, dtype, shape against offsets, offsets contiguous and covering the tensor bytes
// exactly, nothing trailing). A bad file is a CheckpointError naming the file and the problem,
// never a partly filled result. Writes go through core/atomic_file.hpp, so a crash never leaves
// half a checkpoint.
//
// sha256_hex / sha256_file_hex give the checksum a checkpoint manifest records (OpenSSL's
// libcrypto, through its EVP interface; a failing call is a CheckpointError).
#pragma once

#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

namespace batchnav {

class CheckpointError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

struct NamedTensor {
  std::string name;
  std::vector<int64_t> shape;  // [] is a scalar (1 element); a 0 anywhere means no elements
  std::vector<float> data;     // product(shape) floats, row-major
};

struct TensorFile {
  std::vector<NamedTensor> tensors;             // in file order (by data offset on load)
  std::map<std::string, std::string> metadata;  // "__metadata__"
  std::string path;                             // set by load_safetensors

  const NamedTensor* find(const std::string& name) const;  // nullptr if absent
  // Throws CheckpointError naming the tensor and the file.
  const NamedTensor& at(const std::string& name) const;
};

// Writes atomically. Throws CheckpointError on bad input (shape/data size mismatch, duplicate or
// empty names, names starting with "__", negative dimensions, strings that are not UTF-8) or
// when the file cannot be written. `kill_before_rename`: AtomicFile::commit's test hook.
void save_safetensors(const std::string& path, const TensorFile& f,
                      const char* kill_before_rename = nullptr);

// Reads and validates the whole file; every problem is a CheckpointError whose message starts
// with the path.
TensorFile load_safetensors(const std::string& path);

// SHA-256 as 64 lowercase hex digits. The file is read in 64 KiB blocks. Both throw
// CheckpointError if OpenSSL fails; sha256_file_hex also if the file cannot be read.
std::string sha256_hex(const std::string& bytes);
std::string sha256_file_hex(const std::string& path);

}  // namespace batchnav
