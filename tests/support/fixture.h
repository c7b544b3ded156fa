// Reader for the .mfx reference fixtures written by tests/fixtures/make_fixtures.py
// (format documented there). Values are stored as float64.
#pragma once
#include <cstdint>
#include <cstring>
#include <fstream>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/tensor.h"

namespace mf::test {

struct FixtureArray {
  Shape shape;
  std::vector<double> data;
  Tensor as_float() const {
    Tensor t = Tensor::empty(shape);
    for (size_t i = 0; i < data.size(); ++i) t.data()[i] = static_cast<float>(data[i]);
    return t;
  }
  TensorD as_double() const { return TensorD::from(shape, data.data()); }
};

class Fixture {
 public:
  // Loads MF_FIXTURE_DIR/<file>; throws naming the file on any format problem.
  explicit Fixture(const std::string& file) {
    path_ = std::string(MF_FIXTURE_DIR) + "/" + file;
    std::ifstream in(path_, std::ios::binary);
    if (!in) throw std::runtime_error("fixture " + path_ + ": cannot open");
    char magic[4];
    uint32_t version = 0, count = 0;
    read(in, magic, 4);
    if (std::memcmp(magic, "MFFX", 4) != 0) throw std::runtime_error("fixture " + path_ + ": bad magic");
    read(in, &version, 4);
    read(in, &count, 4);
    if (version != 1) throw std::runtime_error("fixture " + path_ + ": unsupported version");
    for (uint32_t i = 0; i < count; ++i) {
      uint32_t len = 0, ndim = 0;
      read(in, &len, 4);
      std::string name(len, '\0');
      read(in, name.data(), len);
      read(in, &ndim, 4);
      FixtureArray a;
      int64_t dims[kMaxDims];
      if (ndim > static_cast<uint32_t>(kMaxDims)) throw std::runtime_error("fixture " + path_ + ": too many dims");
      read(in, dims, 8 * ndim);
      a.shape = Shape::from(dims, static_cast<int>(ndim));
      a.data.resize(static_cast<size_t>(a.shape.numel()));
      read(in, a.data.data(), 8 * a.data.size());
      arrays_[name] = std::move(a);
    }
  }
  const FixtureArray& operator[](const std::string& name) const {
    auto it = arrays_.find(name);
    if (it == arrays_.end()) throw std::runtime_error("fixture " + path_ + ": no tensor '" + name + "'");
    return it->second;
  }
  bool has(const std::string& name) const { return arrays_.count(name) > 0; }

 private:
  void read(std::ifstream& in, void* dst, size_t n) {
    in.read(static_cast<char*>(dst), static_cast<std::streamsize>(n));
    if (!in) throw std::runtime_error("fixture " + path_ + ": truncated");
  }
  std::string path_;
  std::map<std::string, FixtureArray> arrays_;
};

}  // namespace mf::test
