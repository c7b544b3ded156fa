// Checkpoint file writer and verifying reader (layout in checkpoint.h). The framing (header,
// sections, checksum trailer) and the atomic write are core/binary_io's; this file says what
// the sections hold.
#include "nn/checkpoint.h"

#include <algorithm>
#include <cstring>
#include <functional>
#include <map>
#include <set>

#include "core/binary_io.h"
#include "nn/optim.h"

namespace mf {

namespace {

using Kind = CheckpointError::Kind;

constexpr char kMagic[9] = "MFCKPT01";
constexpr uint32_t kDtypeF32 = 1;
constexpr uint32_t kDtypeI32 = 2;

CheckpointWriteHook g_write_hook = nullptr;

void hook(const char* stage) {
  if (g_write_hook) g_write_hook(stage);
}

std::string label_of(const std::string& path) { return "checkpoint '" + path + "'"; }

[[noreturn]] void fail(Kind kind, const std::string& path, const std::string& what) {
  throw CheckpointError(kind, label_of(path) + ": " + what);
}

// core/binary_io's errors as CheckpointError (same message; BadMagic reads "not a checkpoint").
[[noreturn]] void rethrow_as_checkpoint_error(const io::FramedFileError& e, const std::string& path) {
  using FK = io::FramedFileError::Kind;
  switch (e.kind()) {
    case FK::BadMagic: fail(Kind::NotACheckpoint, path, "not a moreflow checkpoint (bad magic bytes at offset 0)");
    case FK::UnsupportedVersion: throw CheckpointError(Kind::UnsupportedVersion, e.what());
    case FK::Truncated: throw CheckpointError(Kind::Truncated, e.what());
    case FK::Corrupt: throw CheckpointError(Kind::Corrupt, e.what());
    case FK::Io: break;
  }
  throw CheckpointError(Kind::Io, e.what());
}

// --- writing ---

void write_shape(io::ByteSink& o, const Shape& s) {
  o.u32(static_cast<uint32_t>(s.ndim));
  for (int i = 0; i < s.ndim; ++i) o.i64(s[i]);
}

// A tensor record: u32 name length, name, u32 dtype, u32 ndim, i64 dims, data.
template <class T>
void write_tensor(io::ByteSink& o, const std::string& name, const BasicTensor<T>& t, uint32_t dtype) {
  o.str(name);
  o.u32(dtype);
  write_shape(o, t.shape());
  const BasicTensor<T> c = t.contiguous();
  o.write(c.data(), sizeof(T) * static_cast<size_t>(c.numel()));
}
void write_tensor(io::ByteSink& o, const std::string& name, const Tensor& t) { write_tensor(o, name, t, kDtypeF32); }
void write_tensor(io::ByteSink& o, const std::string& name, const IndexTensor& t) {
  write_tensor(o, name, t, kDtypeI32);
}

struct Section {
  uint32_t tag;
  std::string name;
  std::function<void(io::ByteSink&)> payload;
};

std::vector<Section> sections_of(const Checkpoint& c) {
  std::vector<Section> s;
  s.push_back({io::section_tag("CONF"), "CONF", [&c](io::ByteSink& o) { o.bytes(c.config.dump()); }});
  s.push_back({io::section_tag("STEP"), "STEP", [&c](io::ByteSink& o) { o.i64(c.step); }});
  s.push_back({io::section_tag("PARM"), "PARM", [&c](io::ByteSink& o) {
                 o.u32(static_cast<uint32_t>(c.parameters.size()));
                 for (const auto& p : c.parameters) write_tensor(o, p.name, p.tensor);
               }});
  s.push_back({io::section_tag("BUFF"), "BUFF", [&c](io::ByteSink& o) {
                 o.u32(static_cast<uint32_t>(c.buffers.size()));
                 for (const auto& p : c.buffers) write_tensor(o, p.name, p.tensor);
               }});
  if (!c.optimizer_kind.empty())
    s.push_back({io::section_tag("OPTM"), "OPTM", [&c](io::ByteSink& o) {
                   o.str(c.optimizer_kind);
                   o.str(c.optimizer_options.dump());
                   o.i64(c.optimizer_steps);
                   o.u32(static_cast<uint32_t>(c.optimizer_state.size()));
                   for (const auto& e : c.optimizer_state) {
                     o.str(e.name);
                     o.i64(e.step);
                     write_tensor(o, "exp_avg", e.exp_avg);
                     write_tensor(o, "exp_avg_sq", e.exp_avg_sq);
                   }
                 }});
  s.push_back({io::section_tag("RNGS"), "RNGS", [&c](io::ByteSink& o) {
                 o.u32(static_cast<uint32_t>(c.rngs.size()));
                 for (const auto& r : c.rngs) {
                   o.str(r.name);
                   o.u64(r.key);
                   o.u64(r.stream);
                   o.u64(r.counter);
                 }
               }});
  s.push_back({io::section_tag("XTNS"), "XTNS", [&c](io::ByteSink& o) {
                 o.u32(static_cast<uint32_t>(c.extra_tensors.size() + c.extra_index_tensors.size()));
                 for (const auto& t : c.extra_tensors) write_tensor(o, t.name, t.tensor);
                 for (const auto& t : c.extra_index_tensors) write_tensor(o, t.name, t.tensor);
               }});
  s.push_back({io::section_tag("XBLB"), "XBLB", [&c](io::ByteSink& o) {
                 o.u32(static_cast<uint32_t>(c.extra_blobs.size()));
                 for (const auto& b : c.extra_blobs) {
                   o.str(b.first);
                   o.u64(b.second.size());
                   o.bytes(b.second);
                 }
               }});
  return s;
}

// The .name of every element of the lists, in order.
template <class... Lists>
std::vector<std::string> names_of(const Lists&... lists) {
  std::vector<std::string> names;
  auto add = [&](const auto& list) {
    for (const auto& e : list) names.push_back(e.name);
  };
  (add(lists), ...);
  return names;
}

void check_unique(const std::vector<std::string>& names, const char* what) {
  std::set<std::string> seen;
  for (const auto& n : names)
    if (!seen.insert(n).second)
      throw std::invalid_argument(std::string("save_checkpoint: ") + what + " '" + n + "' appears twice");
}

// --- reading ---

// One tensor record from a section payload; dtype says which of the two outputs is filled.
// Every length is checked against what is left of the section before anything is allocated.
void read_tensor(io::ByteReader& in, std::string& name, uint32_t& dtype, Tensor& f32, IndexTensor& i32,
                 const std::string& what) {
  name = in.str(what + " name");
  dtype = in.u32(what + " '" + name + "' dtype");
  if (dtype != kDtypeF32 && dtype != kDtypeI32) in.fail(what + " '" + name + "': unknown dtype " + std::to_string(dtype));
  const uint32_t ndim = in.u32(what + " '" + name + "' ndim");
  if (ndim > static_cast<uint32_t>(kMaxDims))
    in.fail(what + " '" + name + "': " + std::to_string(ndim) + " dims (at most 6)");
  Shape s;
  uint64_t numel = 1;
  for (uint32_t i = 0; i < ndim; ++i) {
    const int64_t d = in.i64(what + " '" + name + "' dims");
    if (d < 0 || (d > 0 && numel > in.remaining() / static_cast<uint64_t>(d)))
      in.fail(what + " '" + name + "': bad dimension " + std::to_string(d));
    numel *= static_cast<uint64_t>(d);
    s.push_back(d);
  }
  if (numel * 4 > in.remaining()) in.fail(what + " '" + name + "' " + s.str() + ": data overruns its section");
  if (dtype == kDtypeF32) {
    f32 = Tensor::empty(s);
    in.read(f32.data(), numel * 4, what + " '" + name + "' data");
  } else {
    i32 = IndexTensor::empty(s);
    in.read(i32.data(), numel * 4, what + " '" + name + "' data");
  }
}

Tensor read_f32_tensor(io::ByteReader& in, std::string& name, const std::string& what) {
  uint32_t dtype;
  Tensor f;
  IndexTensor i;
  read_tensor(in, name, dtype, f, i, what);
  if (dtype != kDtypeF32) in.fail(what + " '" + name + "': expected float32 data");
  return f;
}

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
    check_unique(names_of(ckpt.parameters, ckpt.buffers), "parameter/buffer");
    check_unique(names_of(ckpt.rngs), "RNG");
    check_unique(names_of(ckpt.extra_tensors, ckpt.extra_index_tensors), "extra tensor");
    std::vector<std::string> blobs;
    for (const auto& b : ckpt.extra_blobs) blobs.push_back(b.first);
    check_unique(blobs, "blob");
    for (const auto& e : ckpt.optimizer_state)
      if (!e.exp_avg.defined() || !e.exp_avg_sq.defined())
        throw std::invalid_argument("save_checkpoint: optimizer state of '" + e.name + "' has no moments");
  }
  const std::vector<Section> sections = sections_of(ckpt);
  try {
    uint64_t body_bytes = 0;
    for (const auto& s : sections) {
      io::CountingSink count;
      io::write_section(count, s.tag, s.payload);
      body_bytes += count.count;
    }
    io::AtomicFileWriter out(path, label_of(path));
    hook("opened");
    io::write_frame_header(out, kMagic, kCheckpointFormatVersion, body_bytes);
    for (const auto& s : sections) {
      io::write_section(out, s.tag, s.payload);
      out.flush_to_file();  // the hook below sees the bytes on disk (a kill test cuts the file here)
      hook(("section:" + s.name).c_str());
    }
    io::finish_framed_file(out, [](const char* stage) { hook(stage); });  // "synced", "renamed"
  } catch (const io::FramedFileError& e) {
    rethrow_as_checkpoint_error(e, path);
  }
}

// --- load ---

Checkpoint load_checkpoint(const std::string& path) {
  Checkpoint c;
  c.source = path;
  try {
    // Checks, in order: magic, size >= header, header checksum, version, length, checksum.
    const io::FramedFile file =
        io::read_framed_file(path, kMagic, kCheckpointFormatVersion, kCheckpointFormatVersion, label_of(path));
    io::ByteReader body(file.bytes.data(), file.body_begin(), file.body_end(), label_of(path));
    bool have_conf = false, have_step = false, have_parm = false;
    std::set<uint32_t> seen;
    while (!body.at_end()) {
      io::Section section = io::next_section(body);
      const uint32_t tag = section.tag;
      io::ByteReader& in = section.payload;
      const std::string sec = "section " + io::section_tag_name(tag);
      if (!seen.insert(tag).second) in.fail(sec + " appears twice");
      if (tag == io::section_tag("CONF")) {
        const uint64_t len = in.remaining();
        const char* text = in.take(len, sec);
        try {
          c.config = nlohmann::json::parse(text, text + len);
        } catch (const std::exception& e) {
          in.fail("config JSON does not parse: " + std::string(e.what()));
        }
        have_conf = true;
      } else if (tag == io::section_tag("STEP")) {
        c.step = in.i64(sec);
        have_step = true;
      } else if (tag == io::section_tag("PARM") || tag == io::section_tag("BUFF")) {
        auto& dst = tag == io::section_tag("PARM") ? c.parameters : c.buffers;
        const uint32_t n = in.u32(sec + " count");
        for (uint32_t i = 0; i < n; ++i) {
          NamedTensor nt;
          nt.tensor = read_f32_tensor(in, nt.name, sec + " tensor");
          dst.push_back(std::move(nt));
        }
        if (tag == io::section_tag("PARM")) have_parm = true;
      } else if (tag == io::section_tag("OPTM")) {
        c.optimizer_kind = in.str(sec + " kind");
        const std::string opts = in.str(sec + " options");
        try {
          c.optimizer_options = nlohmann::json::parse(opts);
        } catch (const std::exception& e) {
          in.fail("optimizer options JSON does not parse: " + std::string(e.what()));
        }
        c.optimizer_steps = in.i64(sec + " steps");
        const uint32_t n = in.u32(sec + " count");
        for (uint32_t i = 0; i < n; ++i) {
          OptimizerEntryState e;
          e.name = in.str(sec + " parameter name");
          e.step = in.i64(sec + " '" + e.name + "' step");
          std::string ignored;
          e.exp_avg = read_f32_tensor(in, ignored, sec + " '" + e.name + "' exp_avg");
          e.exp_avg_sq = read_f32_tensor(in, ignored, sec + " '" + e.name + "' exp_avg_sq");
          c.optimizer_state.push_back(std::move(e));
        }
      } else if (tag == io::section_tag("RNGS")) {
        const uint32_t n = in.u32(sec + " count");
        for (uint32_t i = 0; i < n; ++i) {
          RngState r;
          r.name = in.str(sec + " name");
          r.key = in.u64(sec + " key");
          r.stream = in.u64(sec + " stream");
          r.counter = in.u64(sec + " counter");
          c.rngs.push_back(r);
        }
      } else if (tag == io::section_tag("XTNS")) {
        const uint32_t n = in.u32(sec + " count");
        for (uint32_t i = 0; i < n; ++i) {
          std::string name;
          uint32_t dtype;
          Tensor ft;
          IndexTensor it;
          read_tensor(in, name, dtype, ft, it, sec + " tensor");
          if (dtype == kDtypeF32) c.extra_tensors.push_back({name, ft});
          else c.extra_index_tensors.push_back({name, it});
        }
      } else if (tag == io::section_tag("XBLB")) {
        const uint32_t n = in.u32(sec + " count");
        for (uint32_t i = 0; i < n; ++i) {
          std::string name = in.str(sec + " name");
          const uint64_t bytes = in.u64(sec + " '" + name + "' length");
          if (bytes > in.remaining()) in.fail(sec + " blob '" + name + "' overruns its section");
          const char* data = in.take(bytes, sec + " blob '" + name + "'");
          c.extra_blobs.emplace_back(std::move(name), std::string(data, bytes));
        }
      }
      // else: a section a later writer added (skipped: next_section already moved past it).
      if (!in.at_end())
        in.fail(sec + ": payload has " + std::to_string(in.remaining()) + " bytes its records do not account for");
    }
    if (!have_conf || !have_step || !have_parm)
      fail(Kind::Corrupt, path,
           std::string("corrupt: required section missing: ") + (!have_conf ? "CONF" : !have_step ? "STEP" : "PARM"));
  } catch (const io::FramedFileError& e) {
    rethrow_as_checkpoint_error(e, path);
  }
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

void check_saved_precision(const nlohmann::json& saved, const std::string& precision, const std::string& source) {
  std::string found = "fp32";
  if (saved.contains("train") && saved["train"].is_object() && saved["train"].contains("precision") &&
      saved["train"]["precision"].is_string())
    found = saved["train"]["precision"].get<std::string>();
  if (found != precision)
    throw CheckpointError(CheckpointError::Kind::ConfigMismatch,
                          source + ": made for a different configuration: field 'train.precision' is \"" + found +
                              "\" in the file, expected \"" + precision + "\"");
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
  // The learning rate it held when saved (the schedule's value at its last step): a run resumed
  // where it ended, which saves again before any step, then writes what the uninterrupted run
  // wrote (found by the real-kill test, tests/vq/test_vq_kill.cpp).
  if (ckpt.optimizer_options.contains("lr") && ckpt.optimizer_options["lr"].is_number())
    opt.set_lr(ckpt.optimizer_options["lr"].get<double>());
}

}  // namespace mf
