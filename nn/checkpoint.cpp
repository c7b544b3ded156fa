// Checkpoint file writer and verifying reader (layout in checkpoint.h).
#include "nn/checkpoint.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>
#include <xxhash.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cinttypes>
#include <cstdio>
#include <cstring>
#include <functional>
#include <map>
#include <set>

#include "nn/optim.h"

namespace mf {

static_assert(std::endian::native == std::endian::little, "checkpoint I/O assumes a little-endian host");

namespace {

using Kind = CheckpointError::Kind;

constexpr char kMagic[8] = {'M', 'F', 'C', 'K', 'P', 'T', '0', '1'};
constexpr uint64_t kHeaderBytes = 32;
constexpr uint64_t kTrailerBytes = 8;
constexpr uint64_t kSectionHeaderBytes = 12;
constexpr uint32_t kDtypeF32 = 1;
constexpr uint32_t kDtypeI32 = 2;

CheckpointWriteHook g_write_hook = nullptr;

void hook(const char* stage) {
  if (g_write_hook) g_write_hook(stage);
}

[[noreturn]] void fail(Kind kind, const std::string& path, const std::string& what) {
  throw CheckpointError(kind, "checkpoint '" + path + "': " + what);
}

uint32_t tag_of(const char (&s)[5]) {
  uint32_t t;
  std::memcpy(&t, s, 4);
  return t;
}
std::string tag_name(uint32_t t) {
  char s[5] = {0};
  std::memcpy(s, &t, 4);
  for (int i = 0; i < 4; ++i)
    if (s[i] < 32 || s[i] > 126) s[i] = '?';
  return s;
}

std::string hex64(uint64_t v) {
  char buf[24];
  std::snprintf(buf, sizeof buf, "0x%016" PRIx64, v);
  return buf;
}

// --- writing ---

class Sink {
 public:
  virtual ~Sink() = default;
  virtual void write(const void* p, size_t n) = 0;
  void u32(uint32_t v) { write(&v, 4); }
  void u64(uint64_t v) { write(&v, 8); }
  void i64(int64_t v) { write(&v, 8); }
  void str(const std::string& s) {
    u32(static_cast<uint32_t>(s.size()));
    write(s.data(), s.size());
  }
  void shape(const Shape& s) {
    u32(static_cast<uint32_t>(s.ndim));
    for (int i = 0; i < s.ndim; ++i) i64(s[i]);
  }
  template <class T>
  void tensor_data(const BasicTensor<T>& t) {
    BasicTensor<T> c = t.contiguous();
    write(c.data(), sizeof(T) * static_cast<size_t>(c.numel()));
  }
  void tensor(const std::string& name, const Tensor& t) {
    str(name);
    u32(kDtypeF32);
    shape(t.shape());
    tensor_data(t);
  }
  void tensor(const std::string& name, const IndexTensor& t) {
    str(name);
    u32(kDtypeI32);
    shape(t.shape());
    tensor_data(t);
  }
};

class CountingSink final : public Sink {
 public:
  uint64_t bytes = 0;
  void write(const void*, size_t n) override { bytes += n; }
};

// Buffered file output that hashes every byte it writes.
class FileSink final : public Sink {
 public:
  FileSink(int fd, std::string path, uint64_t total_bytes)
      : fd_(fd), path_(std::move(path)), state_(XXH3_createState()) {
    if (!state_) throw std::bad_alloc();
    XXH3_64bits_reset(state_);
    buffer_.resize(static_cast<size_t>(std::min<uint64_t>(total_bytes, 1 << 20)));
  }
  ~FileSink() override { XXH3_freeState(state_); }
  void write(const void* p, size_t n) override {
    XXH3_64bits_update(state_, p, n);
    raw(p, n);
  }
  // Bytes that are not hashed (the trailer).
  void raw(const void* p, size_t n) {
    const char* src = static_cast<const char*>(p);
    while (n > 0) {
      const size_t take = std::min(n, buffer_.size() - used_);
      std::memcpy(buffer_.data() + used_, src, take);
      used_ += take;
      src += take;
      n -= take;
      if (used_ == buffer_.size()) flush();
    }
  }
  void flush() {
    size_t done = 0;
    while (done < used_) {
      const ssize_t w = ::write(fd_, buffer_.data() + done, used_ - done);
      if (w < 0) {
        if (errno == EINTR) continue;
        fail(Kind::Io, path_, std::string("write failed: ") + std::strerror(errno));
      }
      done += static_cast<size_t>(w);
    }
    used_ = 0;
  }
  uint64_t digest() const { return XXH3_64bits_digest(state_); }

 private:
  int fd_;
  std::string path_;
  XXH3_state_t* state_;
  std::vector<char> buffer_;
  size_t used_ = 0;
};

struct Section {
  uint32_t tag;
  std::string name;
  std::function<void(Sink&)> payload;
};

std::vector<Section> sections_of(const Checkpoint& c) {
  std::vector<Section> s;
  s.push_back({tag_of("CONF"), "CONF", [&c](Sink& o) {
                 const std::string j = c.config.dump();
                 o.write(j.data(), j.size());
               }});
  s.push_back({tag_of("STEP"), "STEP", [&c](Sink& o) { o.i64(c.step); }});
  s.push_back({tag_of("PARM"), "PARM", [&c](Sink& o) {
                 o.u32(static_cast<uint32_t>(c.parameters.size()));
                 for (const auto& p : c.parameters) o.tensor(p.name, p.tensor);
               }});
  s.push_back({tag_of("BUFF"), "BUFF", [&c](Sink& o) {
                 o.u32(static_cast<uint32_t>(c.buffers.size()));
                 for (const auto& p : c.buffers) o.tensor(p.name, p.tensor);
               }});
  if (!c.optimizer_kind.empty())
    s.push_back({tag_of("OPTM"), "OPTM", [&c](Sink& o) {
                   o.str(c.optimizer_kind);
                   o.str(c.optimizer_options.dump());
                   o.i64(c.optimizer_steps);
                   o.u32(static_cast<uint32_t>(c.optimizer_state.size()));
                   for (const auto& e : c.optimizer_state) {
                     o.str(e.name);
                     o.i64(e.step);
                     o.tensor("exp_avg", e.exp_avg);
                     o.tensor("exp_avg_sq", e.exp_avg_sq);
                   }
                 }});
  s.push_back({tag_of("RNGS"), "RNGS", [&c](Sink& o) {
                 o.u32(static_cast<uint32_t>(c.rngs.size()));
                 for (const auto& r : c.rngs) {
                   o.str(r.name);
                   o.u64(r.key);
                   o.u64(r.stream);
                   o.u64(r.counter);
                 }
               }});
  s.push_back({tag_of("XTNS"), "XTNS", [&c](Sink& o) {
                 o.u32(static_cast<uint32_t>(c.extra_tensors.size() + c.extra_index_tensors.size()));
                 for (const auto& t : c.extra_tensors) o.tensor(t.name, t.tensor);
                 for (const auto& t : c.extra_index_tensors) o.tensor(t.name, t.tensor);
               }});
  s.push_back({tag_of("XBLB"), "XBLB", [&c](Sink& o) {
                 o.u32(static_cast<uint32_t>(c.extra_blobs.size()));
                 for (const auto& b : c.extra_blobs) {
                   o.str(b.first);
                   o.u64(b.second.size());
                   o.write(b.second.data(), b.second.size());
                 }
               }});
  return s;
}

void check_unique(const std::vector<std::string>& names, const char* what) {
  std::set<std::string> seen;
  for (const auto& n : names)
    if (!seen.insert(n).second)
      throw std::invalid_argument(std::string("save_checkpoint: ") + what + " '" + n + "' appears twice");
}

std::string directory_of(const std::string& path) {
  const size_t slash = path.find_last_of('/');
  if (slash == std::string::npos) return ".";
  if (slash == 0) return "/";
  return path.substr(0, slash);
}

// --- reading ---

class FileSource {
 public:
  FileSource(std::FILE* f, std::string path, uint64_t pos, uint64_t end)
      : f_(f), path_(std::move(path)), pos_(pos), end_(end) {}
  uint64_t pos() const { return pos_; }
  uint64_t remaining() const { return limit_ - pos_; }
  void set_limit(uint64_t limit) { limit_ = limit; }
  uint64_t end() const { return end_; }
  void read(void* dst, uint64_t n, const std::string& what) {
    if (n > limit_ - pos_)
      fail(Kind::Corrupt, path_, what + " overruns its section (needs " + std::to_string(n) + " bytes at offset " +
                                     std::to_string(pos_) + ", " + std::to_string(limit_ - pos_) + " left)");
    if (n && std::fread(dst, 1, n, f_) != n) fail(Kind::Io, path_, "read failed at offset " + std::to_string(pos_));
    pos_ += n;
  }
  void skip(uint64_t n) {
    if (std::fseek(f_, static_cast<long>(n), SEEK_CUR) != 0) fail(Kind::Io, path_, "seek failed");
    pos_ += n;
  }
  uint32_t u32(const std::string& what) {
    uint32_t v;
    read(&v, 4, what);
    return v;
  }
  uint64_t u64(const std::string& what) {
    uint64_t v;
    read(&v, 8, what);
    return v;
  }
  int64_t i64(const std::string& what) {
    int64_t v;
    read(&v, 8, what);
    return v;
  }
  std::string str(const std::string& what) {
    const uint32_t n = u32(what);
    if (n > remaining()) fail(Kind::Corrupt, path_, what + ": string length " + std::to_string(n) + " overruns its section");
    std::string s(n, '\0');
    read(s.data(), n, what);
    return s;
  }
  // One tensor record; dtype says which of the two outputs is filled.
  void tensor(std::string& name, uint32_t& dtype, Tensor& f32, IndexTensor& i32, const std::string& what) {
    name = str(what + " name");
    dtype = u32(what + " '" + name + "' dtype");
    if (dtype != kDtypeF32 && dtype != kDtypeI32)
      fail(Kind::Corrupt, path_, what + " '" + name + "': unknown dtype " + std::to_string(dtype));
    const uint32_t ndim = u32(what + " '" + name + "' ndim");
    if (ndim > static_cast<uint32_t>(kMaxDims))
      fail(Kind::Corrupt, path_, what + " '" + name + "': " + std::to_string(ndim) + " dims (at most 6)");
    Shape s;
    uint64_t numel = 1;
    for (uint32_t i = 0; i < ndim; ++i) {
      const int64_t d = i64(what + " '" + name + "' dims");
      if (d < 0 || (d > 0 && numel > remaining() / static_cast<uint64_t>(d)))
        fail(Kind::Corrupt, path_, what + " '" + name + "': bad dimension " + std::to_string(d));
      numel *= static_cast<uint64_t>(d);
      s.push_back(d);
    }
    if (numel * 4 > remaining())
      fail(Kind::Corrupt, path_, what + " '" + name + "' " + s.str() + ": data overruns its section");
    if (dtype == kDtypeF32) {
      f32 = Tensor::empty(s);
      read(f32.data(), numel * 4, what + " '" + name + "' data");
    } else {
      i32 = IndexTensor::empty(s);
      read(i32.data(), numel * 4, what + " '" + name + "' data");
    }
  }
  Tensor f32_tensor(std::string& name, const std::string& what) {
    uint32_t dtype;
    Tensor f;
    IndexTensor i;
    tensor(name, dtype, f, i, what);
    if (dtype != kDtypeF32) fail(Kind::Corrupt, path_, what + " '" + name + "': expected float32 data");
    return f;
  }

 private:
  std::FILE* f_;
  std::string path_;
  uint64_t pos_;
  uint64_t end_;
  uint64_t limit_ = 0;
};

struct FileCloser {
  std::FILE* f;
  ~FileCloser() {
    if (f) std::fclose(f);
  }
};

}  // namespace

const char* checkpoint_error_kind_name(CheckpointError::Kind kind) {
  switch (kind) {
    case Kind::Io: return "io";
    case Kind::NotACheckpoint: return "not a checkpoint";
    case Kind::UnsupportedVersion: return "unsupported version";
    case Kind::Truncated: return "truncated";
    case Kind::Corrupt: return "corrupt";
    case Kind::ConfigMismatch: return "config mismatch";
    case Kind::MissingEntry: return "missing entry";
    case Kind::UnexpectedEntry: return "unexpected entry";
    case Kind::ShapeMismatch: return "shape mismatch";
  }
  return "?";
}

void set_checkpoint_write_hook_for_testing(CheckpointWriteHook h) { g_write_hook = h; }

// --- Checkpoint members ---

namespace {
template <class V>
bool has_name(const V& v, const std::string& name) {
  for (const auto& e : v)
    if (e.name == name) return true;
  return false;
}
std::string where(const Checkpoint& c) { return c.source.empty() ? std::string("<memory>") : c.source; }
}  // namespace

void Checkpoint::add_rng(const std::string& name, const Rng& r) {
  if (has_name(rngs, name)) throw std::invalid_argument("Checkpoint::add_rng: '" + name + "' added twice");
  rngs.push_back({name, r.key(), r.stream(), r.counter()});
}
void Checkpoint::add_tensor(const std::string& name, const Tensor& t) {
  if (has_name(extra_tensors, name) || has_name(extra_index_tensors, name))
    throw std::invalid_argument("Checkpoint::add_tensor: '" + name + "' added twice");
  extra_tensors.push_back({name, t.detach()});
}
void Checkpoint::add_index_tensor(const std::string& name, const IndexTensor& t) {
  if (has_name(extra_tensors, name) || has_name(extra_index_tensors, name))
    throw std::invalid_argument("Checkpoint::add_index_tensor: '" + name + "' added twice");
  extra_index_tensors.push_back({name, t});
}
void Checkpoint::add_blob(const std::string& name, const std::string& bytes) {
  if (has_blob(name)) throw std::invalid_argument("Checkpoint::add_blob: '" + name + "' added twice");
  extra_blobs.emplace_back(name, bytes);
}
Rng Checkpoint::rng(const std::string& name) const {
  for (const auto& r : rngs)
    if (r.name == name) return Rng::restore(r.key, r.stream, r.counter);
  fail(Kind::MissingEntry, where(*this), "no RNG state '" + name + "' in the file");
}
Tensor Checkpoint::tensor(const std::string& name) const {
  for (const auto& t : extra_tensors)
    if (t.name == name) return t.tensor;
  fail(Kind::MissingEntry, where(*this), "no extra float tensor '" + name + "' in the file");
}
IndexTensor Checkpoint::index_tensor(const std::string& name) const {
  for (const auto& t : extra_index_tensors)
    if (t.name == name) return t.tensor;
  fail(Kind::MissingEntry, where(*this), "no extra int32 tensor '" + name + "' in the file");
}
const std::string& Checkpoint::blob(const std::string& name) const {
  for (const auto& b : extra_blobs)
    if (b.first == name) return b.second;
  fail(Kind::MissingEntry, where(*this), "no blob '" + name + "' in the file");
}
bool Checkpoint::has_blob(const std::string& name) const {
  for (const auto& b : extra_blobs)
    if (b.first == name) return true;
  return false;
}
bool Checkpoint::has_tensor(const std::string& name) const {
  return has_name(extra_tensors, name) || has_name(extra_index_tensors, name);
}

Checkpoint make_checkpoint(const Module& model, const AdamW* optimizer, nlohmann::json config, int64_t step) {
  Checkpoint c;
  c.config = std::move(config);
  c.step = step;
  c.parameters = model.named_parameters();
  c.buffers = model.named_buffers();
  for (const auto& [name, rng] : model.named_rng_states()) c.add_rng(kModelRngPrefix + name, rng);
  if (optimizer) {
    c.optimizer_kind = "adamw";
    const AdamWOptions& o = optimizer->options();
    c.optimizer_options = {{"lr", o.lr}, {"beta1", o.beta1}, {"beta2", o.beta2}, {"eps", o.eps},
                           {"weight_decay", o.weight_decay}};
    c.optimizer_steps = optimizer->num_steps();
    for (size_t i = 0; i < optimizer->size(); ++i) {
      const AdamWParamState& st = optimizer->state(i);
      if (st.step == 0) continue;  // never updated: nothing to restore
      c.optimizer_state.push_back({optimizer->name(i), st.step, st.exp_avg, st.exp_avg_sq});
    }
  }
  return c;
}

// --- save ---

void save_checkpoint(const std::string& path, const Checkpoint& ckpt) {
  {
    std::vector<std::string> names;
    for (const auto& p : ckpt.parameters) names.push_back(p.name);
    for (const auto& p : ckpt.buffers) names.push_back(p.name);
    check_unique(names, "parameter/buffer");
    names.clear();
    for (const auto& r : ckpt.rngs) names.push_back(r.name);
    check_unique(names, "RNG");
    names.clear();
    for (const auto& t : ckpt.extra_tensors) names.push_back(t.name);
    for (const auto& t : ckpt.extra_index_tensors) names.push_back(t.name);
    check_unique(names, "extra tensor");
    names.clear();
    for (const auto& b : ckpt.extra_blobs) names.push_back(b.first);
    check_unique(names, "blob");
    for (const auto& e : ckpt.optimizer_state)
      if (!e.exp_avg.defined() || !e.exp_avg_sq.defined())
        throw std::invalid_argument("save_checkpoint: optimizer state of '" + e.name + "' has no moments");
  }
  const std::vector<Section> sections = sections_of(ckpt);
  std::vector<uint64_t> lengths;
  uint64_t total = kHeaderBytes + kTrailerBytes;
  for (const auto& s : sections) {
    CountingSink count;
    s.payload(count);
    lengths.push_back(count.bytes);
    total += kSectionHeaderBytes + count.bytes;
  }

  const std::string tmp = path + ".tmp." + std::to_string(static_cast<long>(::getpid()));
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) fail(Kind::Io, path, "cannot create '" + tmp + "': " + std::strerror(errno));
  bool fd_open = true;
  try {
    hook("opened");
    FileSink out(fd, tmp, total);
    char header[kHeaderBytes];
    std::memcpy(header, kMagic, 8);
    const uint32_t version = kCheckpointFormatVersion, flags = 0;
    std::memcpy(header + 8, &version, 4);
    std::memcpy(header + 12, &flags, 4);
    std::memcpy(header + 16, &total, 8);
    const uint64_t header_hash = XXH3_64bits(header, 24);
    std::memcpy(header + 24, &header_hash, 8);
    out.write(header, kHeaderBytes);
    for (size_t i = 0; i < sections.size(); ++i) {
      out.u32(sections[i].tag);
      out.u64(lengths[i]);
      sections[i].payload(out);
      out.flush();  // the hook below sees the bytes on disk (a kill test cuts the file here)
      hook(("section:" + sections[i].name).c_str());
    }
    const uint64_t digest = out.digest();
    out.raw(&digest, 8);
    out.flush();
    if (::fsync(fd) != 0) fail(Kind::Io, path, "fsync of '" + tmp + "' failed: " + std::strerror(errno));
    fd_open = false;
    if (::close(fd) != 0) fail(Kind::Io, path, "close of '" + tmp + "' failed: " + std::strerror(errno));
    hook("synced");
    if (std::rename(tmp.c_str(), path.c_str()) != 0)
      fail(Kind::Io, path, "cannot rename '" + tmp + "' over it: " + std::strerror(errno));
  } catch (...) {
    if (fd_open) ::close(fd);
    ::unlink(tmp.c_str());
    throw;
  }
  hook("renamed");
  // Make the rename itself durable.
  const std::string dir = directory_of(path);
  const int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
  if (dfd < 0) fail(Kind::Io, path, "cannot open directory '" + dir + "' to fsync it: " + std::strerror(errno));
  const int rc = ::fsync(dfd);
  const int err = errno;
  ::close(dfd);
  if (rc != 0) fail(Kind::Io, path, "fsync of directory '" + dir + "' failed: " + std::strerror(err));
}

// --- load ---

Checkpoint load_checkpoint(const std::string& path) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) fail(Kind::Io, path, std::string("cannot open: ") + std::strerror(errno));
  FileCloser closer{f};
  struct stat st;
  if (::fstat(::fileno(f), &st) != 0) fail(Kind::Io, path, std::string("cannot stat: ") + std::strerror(errno));
  const uint64_t size = static_cast<uint64_t>(st.st_size);

  // 1. Header.
  char header[kHeaderBytes];
  const size_t got = std::fread(header, 1, kHeaderBytes, f);
  if (std::memcmp(header, kMagic, std::min<size_t>(got, 8)) != 0)
    fail(Kind::NotACheckpoint, path, "not a moreflow checkpoint (bad magic bytes at offset 0)");
  if (size < kHeaderBytes)
    fail(Kind::Truncated, path, "truncated: file ends at byte " + std::to_string(size) + ", expected at least " +
                                    std::to_string(kHeaderBytes) + " (the header)");
  if (got != kHeaderBytes) fail(Kind::Io, path, "cannot read the header");
  uint64_t header_hash, length;
  uint32_t version;
  std::memcpy(&version, header + 8, 4);
  std::memcpy(&length, header + 16, 8);
  std::memcpy(&header_hash, header + 24, 8);
  if (XXH3_64bits(header, 24) != header_hash) fail(Kind::Corrupt, path, "corrupt: header checksum mismatch");
  if (version != kCheckpointFormatVersion)
    fail(Kind::UnsupportedVersion, path, "format version " + std::to_string(version) + ", this build reads version " +
                                             std::to_string(kCheckpointFormatVersion));
  if (length < kHeaderBytes + kTrailerBytes)
    fail(Kind::Corrupt, path, "corrupt: header states a length of " + std::to_string(length) + " bytes");
  if (size < length)
    fail(Kind::Truncated, path, "truncated: file ends at byte " + std::to_string(size) + ", expected " + std::to_string(length));
  if (size > length)
    fail(Kind::Corrupt, path, "corrupt: file has " + std::to_string(size) + " bytes, its header says " +
                                  std::to_string(length) + " (trailing bytes)");

  // 2. Checksum of everything before the trailer.
  {
    XXH3_state_t* state = XXH3_createState();
    if (!state) throw std::bad_alloc();
    XXH3_64bits_reset(state);
    XXH3_64bits_update(state, header, kHeaderBytes);
    uint64_t left = length - kTrailerBytes - kHeaderBytes;
    std::vector<char> buf(static_cast<size_t>(std::max<uint64_t>(1, std::min<uint64_t>(left, 1 << 20))));
    while (left > 0) {
      const size_t n = static_cast<size_t>(std::min<uint64_t>(left, buf.size()));
      if (std::fread(buf.data(), 1, n, f) != n) {
        XXH3_freeState(state);
        fail(Kind::Io, path, "read failed while verifying the checksum");
      }
      XXH3_64bits_update(state, buf.data(), n);
      left -= n;
    }
    const uint64_t computed = XXH3_64bits_digest(state);
    XXH3_freeState(state);
    uint64_t stored;
    if (std::fread(&stored, 1, 8, f) != 8) fail(Kind::Io, path, "cannot read the checksum");
    if (stored != computed)
      fail(Kind::Corrupt, path, "corrupt: checksum mismatch (stored " + hex64(stored) + ", computed " + hex64(computed) + ")");
  }

  // 3. Sections.
  if (std::fseek(f, static_cast<long>(kHeaderBytes), SEEK_SET) != 0) fail(Kind::Io, path, "seek failed");
  const uint64_t body_end = length - kTrailerBytes;
  FileSource in(f, path, kHeaderBytes, body_end);
  Checkpoint c;
  c.source = path;
  bool have_conf = false, have_step = false, have_parm = false;
  std::set<uint32_t> seen;
  while (in.pos() < body_end) {
    in.set_limit(body_end);
    const uint32_t tag = in.u32("section tag");
    const uint64_t len = in.u64("section length");
    if (len > body_end - in.pos())
      fail(Kind::Corrupt, path, "section " + tag_name(tag) + " (" + std::to_string(len) + " bytes at offset " +
                                    std::to_string(in.pos()) + ") overruns the file");
    if (!seen.insert(tag).second) fail(Kind::Corrupt, path, "section " + tag_name(tag) + " appears twice");
    const uint64_t section_end = in.pos() + len;
    in.set_limit(section_end);
    const std::string sec = "section " + tag_name(tag);
    if (tag == tag_of("CONF")) {
      std::string text(len, '\0');
      in.read(text.data(), len, sec);
      try {
        c.config = nlohmann::json::parse(text);
      } catch (const std::exception& e) {
        fail(Kind::Corrupt, path, "config JSON does not parse: " + std::string(e.what()));
      }
      have_conf = true;
    } else if (tag == tag_of("STEP")) {
      c.step = in.i64(sec);
      have_step = true;
    } else if (tag == tag_of("PARM") || tag == tag_of("BUFF")) {
      auto& dst = tag == tag_of("PARM") ? c.parameters : c.buffers;
      const uint32_t n = in.u32(sec + " count");
      for (uint32_t i = 0; i < n; ++i) {
        NamedTensor nt;
        nt.tensor = in.f32_tensor(nt.name, sec + " tensor");
        dst.push_back(std::move(nt));
      }
      if (tag == tag_of("PARM")) have_parm = true;
    } else if (tag == tag_of("OPTM")) {
      c.optimizer_kind = in.str(sec + " kind");
      const std::string opts = in.str(sec + " options");
      try {
        c.optimizer_options = nlohmann::json::parse(opts);
      } catch (const std::exception& e) {
        fail(Kind::Corrupt, path, "optimizer options JSON does not parse: " + std::string(e.what()));
      }
      c.optimizer_steps = in.i64(sec + " steps");
      const uint32_t n = in.u32(sec + " count");
      for (uint32_t i = 0; i < n; ++i) {
        OptimizerEntryState e;
        e.name = in.str(sec + " parameter name");
        e.step = in.i64(sec + " '" + e.name + "' step");
        std::string ignored;
        e.exp_avg = in.f32_tensor(ignored, sec + " '" + e.name + "' exp_avg");
        e.exp_avg_sq = in.f32_tensor(ignored, sec + " '" + e.name + "' exp_avg_sq");
        c.optimizer_state.push_back(std::move(e));
      }
    } else if (tag == tag_of("RNGS")) {
      const uint32_t n = in.u32(sec + " count");
      for (uint32_t i = 0; i < n; ++i) {
        RngState r;
        r.name = in.str(sec + " name");
        r.key = in.u64(sec + " key");
        r.stream = in.u64(sec + " stream");
        r.counter = in.u64(sec + " counter");
        c.rngs.push_back(r);
      }
    } else if (tag == tag_of("XTNS")) {
      const uint32_t n = in.u32(sec + " count");
      for (uint32_t i = 0; i < n; ++i) {
        std::string name;
        uint32_t dtype;
        Tensor ft;
        IndexTensor it;
        in.tensor(name, dtype, ft, it, sec + " tensor");
        if (dtype == kDtypeF32) c.extra_tensors.push_back({name, ft});
        else c.extra_index_tensors.push_back({name, it});
      }
    } else if (tag == tag_of("XBLB")) {
      const uint32_t n = in.u32(sec + " count");
      for (uint32_t i = 0; i < n; ++i) {
        std::string name = in.str(sec + " name");
        const uint64_t bytes = in.u64(sec + " '" + name + "' length");
        if (bytes > in.remaining()) fail(Kind::Corrupt, path, sec + " blob '" + name + "' overruns its section");
        std::string data(bytes, '\0');
        in.read(data.data(), bytes, sec + " blob '" + name + "'");
        c.extra_blobs.emplace_back(std::move(name), std::move(data));
      }
    } else {
      in.skip(len);  // a section a later writer added
    }
    if (in.pos() != section_end)
      fail(Kind::Corrupt, path, sec + ": payload is " + std::to_string(in.pos() - (section_end - len)) +
                                    " bytes, its length field says " + std::to_string(len));
  }
  if (!have_conf || !have_step || !have_parm)
    fail(Kind::Corrupt, path, std::string("required section missing: ") + (!have_conf ? "CONF" : !have_step ? "STEP" : "PARM"));
  return c;
}

// --- matching against the running program ---

namespace {
void compare_json(const nlohmann::json& saved, const nlohmann::json& expected, const std::string& field,
                  const std::string& source) {
  if (expected.is_object()) {
    if (!saved.is_object())
      fail(Kind::ConfigMismatch, source, "made for a different configuration: field '" + field + "' is " +
                                             saved.dump() + " in the file, expected an object");
    for (auto it = expected.begin(); it != expected.end(); ++it) {
      const std::string sub = field.empty() ? it.key() : field + "." + it.key();
      if (!saved.contains(it.key()))
        fail(Kind::ConfigMismatch, source, "made for a different configuration: field '" + sub +
                                               "' is missing in the file, expected " + it.value().dump());
      compare_json(saved[it.key()], it.value(), sub, source);
    }
    return;
  }
  if (saved != expected)
    fail(Kind::ConfigMismatch, source, "made for a different configuration: field '" + field + "' is " +
                                           saved.dump() + " in the file, expected " + expected.dump());
}
}  // namespace

void check_config(const nlohmann::json& saved, const nlohmann::json& expected, const std::string& source) {
  compare_json(saved, expected, "", source);
}

namespace {
// Checks that the file's entries and the model's match one to one with equal shapes.
void check_named(const std::vector<NamedTensor>& file, const std::vector<NamedTensor>& model, const char* what,
                 const std::string& source) {
  std::map<std::string, const Tensor*> by_name;
  for (const auto& nt : file) by_name[nt.name] = &nt.tensor;
  std::set<std::string> model_names;
  for (const auto& nt : model) {
    model_names.insert(nt.name);
    auto it = by_name.find(nt.name);
    if (it == by_name.end())
      fail(Kind::MissingEntry, source, std::string(what) + " '" + nt.name + "' " + nt.tensor.shape().str() +
                                           " of the model is missing from the file");
    if (it->second->shape() != nt.tensor.shape())
      fail(Kind::ShapeMismatch, source, std::string(what) + " '" + nt.name + "' has shape " +
                                            it->second->shape().str() + " in the file, the model expects " +
                                            nt.tensor.shape().str());
  }
  for (const auto& nt : file)
    if (!model_names.count(nt.name))
      fail(Kind::UnexpectedEntry, source, "the file has " + std::string(what) + " '" + nt.name + "' " +
                                              nt.tensor.shape().str() + " that the model does not have");
}
void copy_named(const std::vector<NamedTensor>& file, const std::vector<NamedTensor>& model) {
  std::map<std::string, const Tensor*> by_name;
  for (const auto& nt : file) by_name[nt.name] = &nt.tensor;
  for (const auto& nt : model) {
    Tensor dst = nt.tensor;
    dst.copy_from_(*by_name.at(nt.name));
  }
}
}  // namespace

void load_module_state(const Checkpoint& ckpt, Module& model) {
  const std::string source = where(ckpt);
  const auto params = model.named_parameters();
  const auto buffers = model.named_buffers();
  // Every check before any copy: a failed load leaves the model untouched.
  check_named(ckpt.parameters, params, "parameter", source);
  check_named(ckpt.buffers, buffers, "buffer", source);
  const std::string prefix = kModelRngPrefix;
  std::set<std::string> model_rngs;
  for (const auto& [name, rng] : model.named_rngs()) {
    model_rngs.insert(prefix + name);
    if (!has_name(ckpt.rngs, prefix + name))
      fail(Kind::MissingEntry, source, "random stream '" + name + "' of the model is missing from the file");
  }
  for (const auto& r : ckpt.rngs)
    if (r.name.compare(0, prefix.size(), prefix) == 0 && !model_rngs.count(r.name))
      fail(Kind::UnexpectedEntry, source, "the file has random stream '" + r.name.substr(prefix.size()) +
                                              "' that the model does not have");
  copy_named(ckpt.parameters, params);
  copy_named(ckpt.buffers, buffers);
  for (auto& [name, rng] : model.named_rngs()) *rng = ckpt.rng(prefix + name);
}

void load_optimizer_state(const Checkpoint& ckpt, AdamW& opt) {
  const std::string source = where(ckpt);
  if (ckpt.optimizer_kind.empty()) fail(Kind::MissingEntry, source, "no optimizer state in the file");
  if (ckpt.optimizer_kind != "adamw")
    fail(Kind::ConfigMismatch, source, "optimizer is '" + ckpt.optimizer_kind + "' in the file, expected 'adamw'");
  const AdamWOptions& o = opt.options();
  const nlohmann::json expected = {{"beta1", o.beta1}, {"beta2", o.beta2}, {"eps", o.eps}, {"weight_decay", o.weight_decay}};
  try {
    compare_json(ckpt.optimizer_options, expected, "", source);
  } catch (const CheckpointError& e) {
    throw CheckpointError(Kind::ConfigMismatch, std::string(e.what()) + " (optimizer option)");
  }
  for (const auto& e : ckpt.optimizer_state) {
    const int64_t i = opt.find(e.name);
    if (i < 0)
      fail(Kind::UnexpectedEntry, source, "the file has optimizer state for parameter '" + e.name +
                                              "' that the optimizer does not manage");
    const Shape& want = opt.param(static_cast<size_t>(i)).shape();
    if (e.exp_avg.shape() != want || e.exp_avg_sq.shape() != want)
      fail(Kind::ShapeMismatch, source, "optimizer state of '" + e.name + "' has shape " + e.exp_avg.shape().str() +
                                            " in the file, the parameter is " + want.str());
  }
  for (size_t i = 0; i < opt.size(); ++i) opt.set_state(opt.name(i), AdamWParamState{});
  for (const auto& e : ckpt.optimizer_state) opt.set_state(e.name, AdamWParamState{e.step, e.exp_avg, e.exp_avg_sq});
  opt.set_num_steps(ckpt.optimizer_steps);
}

}  // namespace mf
