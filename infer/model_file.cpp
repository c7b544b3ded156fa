// Writer and verifying reader of the .mfm model file (see model_file.h).
#include "infer/model_file.h"

#include <fcntl.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>
#include <xxhash.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>

#include "core/binary_io.h"

namespace mf::infer {

namespace {

uint64_t align_up(uint64_t v) { return (v + kModelAlign - 1) / kModelAlign * kModelAlign; }

void put_u32(unsigned char* p, uint32_t v) { std::memcpy(p, &v, 4); }
void put_u64(unsigned char* p, uint64_t v) { std::memcpy(p, &v, 8); }
uint32_t get_u32(const unsigned char* p) { uint32_t v; std::memcpy(&v, p, 4); return v; }
uint64_t get_u64(const unsigned char* p) { uint64_t v; std::memcpy(&v, p, 8); return v; }

std::string shape_str(const std::vector<int64_t>& s) {
  std::string out = "[";
  for (size_t i = 0; i < s.size(); ++i) out += (i ? ", " : "") + std::to_string(s[i]);
  return out + "]";
}

}  // namespace

void ModelFileWriter::add_bytes(const std::string& name, const char* dtype, const std::vector<int64_t>& shape,
                                const void* data, size_t element_bytes) {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  Entry e{name, dtype, shape, std::vector<unsigned char>(static_cast<size_t>(n) * element_bytes)};
  if (n) std::memcpy(e.bytes.data(), data, e.bytes.size());
  entries_.push_back(std::move(e));
}

void ModelFileWriter::add(const std::string& name, const std::vector<int64_t>& shape, const float* data) {
  add_bytes(name, "f32", shape, data, sizeof(float));
}

void ModelFileWriter::add(const std::string& name, const std::vector<int64_t>& shape, const double* data) {
  add_bytes(name, "f64", shape, data, sizeof(double));
}

std::vector<unsigned char> ModelFileWriter::serialize() const {
  nlohmann::json meta = meta_;
  nlohmann::json table = nlohmann::json::array();
  uint64_t off = 0;
  for (const Entry& e : entries_) {
    table.push_back({{"name", e.name}, {"dtype", e.dtype}, {"shape", e.shape}, {"offset", off}, {"bytes", e.bytes.size()}});
    off = align_up(off + e.bytes.size());
  }
  meta["tensors"] = table;
  const std::string text = meta.dump();
  const uint64_t meta_offset = kModelHeaderBytes, data_offset = align_up(meta_offset + text.size());
  const uint64_t file_bytes = data_offset + off;
  std::vector<unsigned char> buf(static_cast<size_t>(file_bytes), 0);
  std::memcpy(buf.data() + meta_offset, text.data(), text.size());
  off = 0;
  for (const Entry& e : entries_) {
    if (!e.bytes.empty()) std::memcpy(buf.data() + data_offset + off, e.bytes.data(), e.bytes.size());
    off = align_up(off + e.bytes.size());
  }
  std::memcpy(buf.data(), kModelMagic, 8);
  put_u32(buf.data() + 8, kModelVersion);
  put_u32(buf.data() + 12, static_cast<uint32_t>(kModelHeaderBytes));
  put_u64(buf.data() + 16, file_bytes);
  put_u64(buf.data() + 24, meta_offset);
  put_u64(buf.data() + 32, text.size());
  put_u64(buf.data() + 40, data_offset);
  put_u64(buf.data() + 48, XXH64(buf.data() + kModelHeaderBytes, file_bytes - kModelHeaderBytes, 0));
  return buf;
}

void ModelFileWriter::write(const std::string& path) const {
  const std::vector<unsigned char> buf = serialize();
  // Written atomically by core's writer (temporary file, fsync, rename, directory fsync): a
  // crash leaves the previous model file intact. Its own XXH3 digest is not used here (the
  // model file's checksum is the XXH64 above).
  io::AtomicFileWriter out(path, "model file '" + path + "'");
  out.write_unhashed(buf.data(), buf.size());
  out.commit();
}

ModelFile::ModelFile(const std::string& path, bool map) : path_(path) {
  const int fd = ::open(path.c_str(), O_RDONLY);
  if (fd < 0) throw ModelFileError(ModelFileError::Io, path + ": cannot open (" + std::strerror(errno) + ")");
  struct stat st {};
  if (::fstat(fd, &st) != 0) {
    ::close(fd);
    throw ModelFileError(ModelFileError::Io, path + ": cannot stat (" + std::strerror(errno) + ")");
  }
  size_ = static_cast<uint64_t>(st.st_size);
  if (size_ < kModelHeaderBytes) {
    ::close(fd);
    throw ModelFileError(ModelFileError::BadFile, path + ": " + std::to_string(size_) +
                                                      " bytes, shorter than the 64-byte model header (not a .mfm file)");
  }
  if (map) {
    void* p = ::mmap(nullptr, size_, PROT_READ, MAP_PRIVATE, fd, 0);
    ::close(fd);
    if (p == MAP_FAILED) throw ModelFileError(ModelFileError::Io, path + ": mmap failed (" + std::strerror(errno) + ")");
    base_ = static_cast<const unsigned char*>(p);
    mapped_ = true;
  } else {
    owned_.resize(static_cast<size_t>(size_ + kModelAlign));
    owned_shift_ = (kModelAlign - reinterpret_cast<uintptr_t>(owned_.data()) % kModelAlign) % kModelAlign;
    unsigned char* dst = owned_.data() + owned_shift_;
    uint64_t done = 0;
    while (done < size_) {
      const ssize_t r = ::read(fd, dst + done, size_ - done);
      if (r < 0 && errno == EINTR) continue;
      if (r <= 0) {
        ::close(fd);
        throw ModelFileError(ModelFileError::Io, path + ": read failed at byte " + std::to_string(done));
      }
      done += static_cast<uint64_t>(r);
    }
    ::close(fd);
    base_ = dst;
  }
  parse();
}

ModelFile::ModelFile(const std::vector<unsigned char>& bytes, const std::string& name) : path_(name) {
  size_ = bytes.size();
  if (size_ < kModelHeaderBytes)
    throw ModelFileError(ModelFileError::BadFile, name + ": " + std::to_string(size_) +
                                                      " bytes, shorter than the 64-byte model header (not a .mfm file)");
  owned_.resize(static_cast<size_t>(size_ + kModelAlign));
  owned_shift_ = (kModelAlign - reinterpret_cast<uintptr_t>(owned_.data()) % kModelAlign) % kModelAlign;
  std::memcpy(owned_.data() + owned_shift_, bytes.data(), bytes.size());
  base_ = owned_.data() + owned_shift_;
  parse();
}

// Verifies the header, checksum and tensor table of base_[0, size_) and fills tensors_.
void ModelFile::parse() {
  const std::string& path = path_;
  auto bad = [&](const std::string& what) { return ModelFileError(ModelFileError::BadFile, path + ": " + what); };
  try {
    if (std::memcmp(base_, kModelMagic, 8) != 0) throw bad("bad magic (expected \"MFMODEL\", not a moreflow model file)");
    const uint32_t version = get_u32(base_ + 8);
    if (version != kModelVersion)
      throw bad("format version " + std::to_string(version) + ", this library reads version " + std::to_string(kModelVersion));
    const uint64_t fb = get_u64(base_ + 16), mo = get_u64(base_ + 24), mb = get_u64(base_ + 32), dof = get_u64(base_ + 40);
    if (get_u32(base_ + 12) != kModelHeaderBytes) throw bad("header size field is not 64");
    if (fb != size_) throw bad("header says " + std::to_string(fb) + " bytes, the file has " + std::to_string(size_) + " (truncated?)");
    // Each sum compared only once its terms are known to fit (mo + mb must not wrap around).
    if (mo < kModelHeaderBytes || mo > size_ || mb > size_ - mo || dof > size_ || dof < mo + mb || dof % kModelAlign)
      throw bad("meta / data offsets outside the file");
    const uint64_t sum = XXH64(base_ + kModelHeaderBytes, size_ - kModelHeaderBytes, 0);
    if (sum != get_u64(base_ + 48)) throw bad("checksum mismatch (xxHash64 of the payload; the file is corrupt)");
    try {
      meta_ = nlohmann::json::parse(reinterpret_cast<const char*>(base_ + mo), reinterpret_cast<const char*>(base_ + mo + mb));
    } catch (const std::exception& e) {
      throw bad(std::string("meta JSON: ") + e.what());
    }
    if (!meta_.is_object() || !meta_.contains("tensors") || !meta_["tensors"].is_array()) throw bad("meta has no tensor table");
    for (const auto& t : meta_["tensors"]) {
      TensorView v;
      const std::string name = t.at("name").get<std::string>();
      v.dtype = t.at("dtype").get<std::string>();
      v.shape = t.at("shape").get<std::vector<int64_t>>();
      const uint64_t off = t.at("offset").get<uint64_t>(), bytes = t.at("bytes").get<uint64_t>();
      // The element count is checked against the file's size as it is multiplied (a shape such
      // as [2^62, 4] must not wrap around to a small count), and so are offset and length.
      int64_t n = 1;
      for (int64_t d : v.shape) {
        if (d < 0) throw bad("tensor " + name + ": negative dimension");
        if (d > 0 && n > static_cast<int64_t>(size_) / d)
          throw bad("tensor " + name + ": shape " + shape_str(v.shape) + " has more elements than the file has bytes");
        n *= d;
      }
      v.numel = n;
      const uint64_t elem = v.dtype == "f64" ? 8 : (v.dtype == "f32" ? 4 : 0);
      if (!elem) throw bad("tensor " + name + ": dtype '" + v.dtype + "' (expected f32 or f64)");
      if (bytes != uint64_t(n) * elem || off % kModelAlign || off > size_ || bytes > size_ || dof + off + bytes > size_)
        throw bad("tensor " + name + ": size or offset does not fit the file");
      v.data = base_ + dof + off;
      tensors_[name] = v;
    }
  } catch (const ModelFileError&) {
    if (mapped_) ::munmap(const_cast<unsigned char*>(base_), size_);
    throw;
  } catch (const std::exception& e) {
    if (mapped_) ::munmap(const_cast<unsigned char*>(base_), size_);
    throw bad(std::string("meta: ") + e.what());
  }
}

ModelFile::~ModelFile() {
  if (mapped_) ::munmap(const_cast<unsigned char*>(base_), size_);
}

const void* ModelFile::lookup(const std::string& name, const char* dtype, const std::vector<int64_t>& shape) const {
  auto it = tensors_.find(name);
  if (it == tensors_.end()) throw ModelFileError(ModelFileError::BadFile, path_ + ": tensor '" + name + "' missing");
  if (it->second.dtype != dtype || it->second.shape != shape)
    throw ModelFileError(ModelFileError::BadFile, path_ + ": tensor '" + name + "' is " + it->second.dtype + " " +
                                                      shape_str(it->second.shape) + ", expected " + dtype + " " + shape_str(shape));
  return it->second.data;
}

const float* ModelFile::f32(const std::string& name, const std::vector<int64_t>& shape) const {
  return static_cast<const float*>(lookup(name, "f32", shape));
}
const double* ModelFile::f64(const std::string& name, const std::vector<int64_t>& shape) const {
  return static_cast<const double*>(lookup(name, "f64", shape));
}

}  // namespace mf::infer
