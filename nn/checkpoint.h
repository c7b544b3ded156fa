// Checkpoints: one versioned binary file holding everything a run needs to continue exactly —
// the config (JSON), the model's parameters and buffers, the optimizer state, RNG states, the
// training step, and extra named tensors/blobs (e.g. a quantizer's EMA statistics and its
// "initialised" flag) — closed by an XXH3-64 checksum of every byte before it.
//
// File layout, version 1 (little endian):
//   [0, 8)    magic "MFCKPT01"
//   [8, 12)   u32 format version (1)
//   [12, 16)  u32 flags (0)
//   [16, 24)  u64 file length in bytes, trailer included
//   [24, 32)  u64 XXH3-64 of bytes [0, 24) (tells a damaged header from a truncated file)
//   sections, each: u32 tag (4 ASCII chars), u64 payload length, payload
//     CONF  config JSON (UTF-8)              STEP  i64 training step
//     PARM  tensors: the module parameters   BUFF  tensors: the module buffers
//     OPTM  optimizer: kind, options JSON, i64 steps, per parameter (name, i64 step, m, v)
//     RNGS  per generator: name, u64 key, stream, counter
//     XTNS  extra tensors                    XBLB  extra blobs: name, u64 length, bytes
//     (tensors: u32 name length, name, u32 dtype 1=f32 2=i32, u32 ndim, i64 dims, data)
//   [len-8, len)  u64 XXH3-64 of bytes [0, len-8)
// Readers skip sections with unknown tags (additive changes need no version bump).
//
// The framing (header, sections, trailer) is core/binary_io.h's framed file, and so is the
// writing: atomic, the bytes go to "<path>.tmp.<pid>", which is flushed and fsync'ed, renamed
// over <path>, and the directory is fsync'ed; a crash at any point leaves the previous file
// intact (a killed writer can leave its .tmp.<pid> file behind; nothing reads it).
// Loading reads the file whole and checks, in order: magic, size >= header, header checksum,
// version, length (truncated vs. trailing bytes), checksum, then every record against its
// section's length; each failure throws CheckpointError with its kind and a message that names
// the file and says which check failed.
#pragma once
#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/rng.h"
#include "core/tensor.h"
#include "nn/module.h"

namespace mf {

// Declared, not included: readers of checkpoints (retargeting, export) do not pull in the
// optimizer; writers and resumers include nn/optim.h themselves.
class AdamW;

constexpr uint32_t kCheckpointFormatVersion = 1;
// RNG entries named "model.<name>" are the module's own streams (Module::register_rng); a
// trainer's streams (data order, ...) use other names.
constexpr const char* kModelRngPrefix = "model.";

class CheckpointError : public std::runtime_error {
 public:
  enum class Kind {
    Io,               // cannot open / read / write / rename
    NotACheckpoint,   // bad magic
    UnsupportedVersion,
    Truncated,        // file ends before the length its header states
    Corrupt,          // header or body checksum mismatch, trailing bytes, malformed section
    ConfigMismatch,   // made for another character / architecture / optimizer setting
    MissingEntry,     // a parameter, buffer, RNG, tensor or blob the caller needs is absent
    UnexpectedEntry,  // the file has a parameter/buffer the model does not
    ShapeMismatch,
  };
  CheckpointError(Kind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}
  Kind kind() const { return kind_; }

 private:
  Kind kind_;
};
const char* checkpoint_error_kind_name(CheckpointError::Kind kind);

struct RngState {
  std::string name;
  uint64_t key = 0, stream = 0, counter = 0;
};

struct NamedIndexTensor {
  std::string name;
  IndexTensor tensor;
};

struct OptimizerEntryState {
  std::string name;  // parameter name
  int64_t step = 0;
  Tensor exp_avg, exp_avg_sq;
};

// What a checkpoint holds. Tensors captured from a live model share its storage (no copy):
// save before the next update. Tensors read from a file are fresh.
struct Checkpoint {
  nlohmann::json config = nlohmann::json::object();
  int64_t step = 0;
  std::vector<NamedTensor> parameters;
  std::vector<NamedTensor> buffers;
  std::string optimizer_kind;  // "adamw", or empty when no optimizer is saved
  nlohmann::json optimizer_options = nlohmann::json::object();
  int64_t optimizer_steps = 0;
  std::vector<OptimizerEntryState> optimizer_state;
  std::vector<RngState> rngs;
  std::vector<NamedTensor> extra_tensors;
  std::vector<NamedIndexTensor> extra_index_tensors;
  std::vector<std::pair<std::string, std::string>> extra_blobs;  // name, bytes

  // Additions (names must be unique within their list; throws std::invalid_argument).
  void add_rng(const std::string& name, const Rng& rng);
  void add_tensor(const std::string& name, const Tensor& t);
  void add_index_tensor(const std::string& name, const IndexTensor& t);
  void add_blob(const std::string& name, const std::string& bytes);
  // Look-ups (throw CheckpointError MissingEntry naming the entry).
  Rng rng(const std::string& name) const;
  Tensor tensor(const std::string& name) const;
  IndexTensor index_tensor(const std::string& name) const;
  const std::string& blob(const std::string& name) const;
  bool has_blob(const std::string& name) const;
  bool has_tensor(const std::string& name) const;

  std::string source;  // the path it was read from (for messages), empty if built in memory
};

// Captures the model's parameters, buffers and random streams ("model.<name>"), and the
// optimizer's state when given.
Checkpoint make_checkpoint(const Module& model, const AdamW* optimizer, nlohmann::json config, int64_t step);

// Writes `ckpt` to `path` atomically (see the header comment). Throws CheckpointError(Io).
void save_checkpoint(const std::string& path, const Checkpoint& ckpt);
// Reads and verifies `path`. Throws CheckpointError naming what failed.
Checkpoint load_checkpoint(const std::string& path);

// Throws ConfigMismatch unless every field of `expected` (recursively; objects compared key by
// key, other values by equality) has the same value in `saved`, naming the first differing
// field by its dotted path: "field 'arch.width' is 256 in the file, expected 512". Fields that
// only `saved` has are ignored: pass what must match (kind, character, architecture).
void check_config(const nlohmann::json& saved, const nlohmann::json& expected, const std::string& source);

// train.precision is part of a run: check_config compares only the fields the resuming config
// has, and an fp32 config omits the field, so this refuses a bf16 checkpoint resumed as fp32
// (and the other way): ConfigMismatch naming 'train.precision' unless `saved`'s (fp32 when
// absent) equals `precision`.
void check_saved_precision(const nlohmann::json& saved, const std::string& precision, const std::string& source);

// Copies the checkpoint's parameters and buffers into `model` (same tensors, data replaced) and
// restores its random streams. Every model entry must be in the file with its shape and vice
// versa; throws MissingEntry / UnexpectedEntry / ShapeMismatch naming the entry, before
// changing anything.
void load_module_state(const Checkpoint& ckpt, Module& model);
// Restores the AdamW state: betas, eps and weight decay must match (ConfigMismatch names the
// option; lr is not compared, the schedule sets it); per-parameter moments are matched by name.
void load_optimizer_state(const Checkpoint& ckpt, AdamW& optimizer);

// Test hook: called at each stage of save_checkpoint ("opened", "section:<TAG>" after each
// section is written, "synced", "renamed"); may throw or _exit() to simulate a failure or a
// kill. nullptr (the default) disables it. Not thread-safe; tests only.
using CheckpointWriteHook = void (*)(const char* stage);
void set_checkpoint_write_hook_for_testing(CheckpointWriteHook hook);

}  // namespace mf
