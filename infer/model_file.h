// The exported retargeter file (.mfm): one self-contained, versioned, checksummed file.
//
//   offset 0   header (64 bytes, little-endian):
//                char magic[8] = "MFMODEL\0"; uint32 version (1); uint32 header_bytes (64);
//                uint64 file_bytes; uint64 meta_offset; uint64 meta_bytes; uint64 data_offset;
//                uint64 checksum = XXH64(bytes [64, file_bytes), seed 0); 8 bytes zero
//   meta       UTF-8 JSON: characters, layouts, stats, conditions, architectures and the tensor
//              table [{"name", "dtype": "f32"|"f64", "shape": [...], "offset", "bytes"}]
//              (offsets relative to data_offset)
//   data       the tensors, each 64-byte aligned, already in the inference layout (W^T [in, out]
//              for linear layers, [k cin, cout] for convs), so a mapped file is used in place.
// The writer writes to PATH.tmp, fsyncs, renames over PATH and fsyncs the folder. The reader
// verifies magic, version, sizes, the checksum and every tensor's range before anything is used.
// Not here: what the tensors mean (infer/engine.h) or how a run is converted (infer/export_flow.h).
#pragma once
#include <cstddef>
#include <cstdint>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace mf::infer {

inline constexpr char kModelMagic[8] = {'M', 'F', 'M', 'O', 'D', 'E', 'L', '\0'};
inline constexpr uint32_t kModelVersion = 1;
inline constexpr uint64_t kModelHeaderBytes = 64;
inline constexpr uint64_t kModelAlign = 64;

// Errors of the reader carry a kind so the C API can map them onto its status codes.
struct ModelFileError : std::runtime_error {
  enum Kind { Io, BadFile } kind;
  ModelFileError(Kind k, const std::string& what) : std::runtime_error(what), kind(k) {}
};

class ModelFileWriter {
 public:
  void add(const std::string& name, const std::vector<int64_t>& shape, const float* data);
  void add(const std::string& name, const std::vector<int64_t>& shape, const double* data);
  nlohmann::json& meta() { return meta_; }
  // Writes atomically; throws std::runtime_error naming the path.
  void write(const std::string& path) const;
  // The file's bytes (what write() writes).
  std::vector<unsigned char> serialize() const;

 private:
  struct Entry {
    std::string name, dtype;
    std::vector<int64_t> shape;
    std::vector<unsigned char> bytes;
  };
  // An entry of prod(shape) elements of `element_bytes` each, copied from `data`.
  void add_bytes(const std::string& name, const char* dtype, const std::vector<int64_t>& shape, const void* data,
                 size_t element_bytes);
  std::vector<Entry> entries_;
  nlohmann::json meta_ = nlohmann::json::object();
};

struct TensorView {
  const void* data = nullptr;
  std::string dtype;  // "f32" | "f64"
  std::vector<int64_t> shape;
  int64_t numel = 0;
};

// A verified model file, read into memory or mapped read-only.
class ModelFile {
 public:
  ModelFile(const std::string& path, bool map);
  // From bytes in memory (ModelFileWriter::serialize), copied and verified the same way; `name`
  // stands for the path in messages.
  ModelFile(const std::vector<unsigned char>& bytes, const std::string& name);
  ~ModelFile();
  ModelFile(const ModelFile&) = delete;
  ModelFile& operator=(const ModelFile&) = delete;

  const nlohmann::json& meta() const { return meta_; }
  // The tensor `name` of dtype f32 and the given shape; throws ModelFileError(BadFile) naming the
  // file, the tensor and both shapes otherwise.
  const float* f32(const std::string& name, const std::vector<int64_t>& shape) const;
  const double* f64(const std::string& name, const std::vector<int64_t>& shape) const;
  bool has(const std::string& name) const { return tensors_.count(name) != 0; }
  uint64_t file_bytes() const { return size_; }
  bool mapped() const { return mapped_; }
  const std::string& path() const { return path_; }

 private:
  const void* lookup(const std::string& name, const char* dtype, const std::vector<int64_t>& shape) const;
  void parse();
  std::string path_;
  bool mapped_ = false;
  const unsigned char* base_ = nullptr;
  uint64_t size_ = 0;
  std::vector<unsigned char> owned_;  // when read (64-byte aligned start: see the constructor)
  size_t owned_shift_ = 0;
  nlohmann::json meta_;
  std::map<std::string, TensorView> tensors_;
};

}  // namespace mf::infer
