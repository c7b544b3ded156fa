// Dataset files: one character's motion clips as per-frame features, ready for the tokenizer
// trainer, in one versioned, checksummed binary file. A dataset holds the character's name and
// spec hash, the feature layout (names and offsets), normalisation statistics computed on the
// training clips, the clips (name, category tag, fps, features [T, D], optionally the raw pose
// track to write the motion back out), and the source / target / eval split (splits.h).
//
// File layout, version 1 (framing from binary_io.h: magic "MFDSET01", header with length and
// header checksum, XXH3-64 trailer over every byte before it):
//   META  (once, first) UTF-8 JSON: {"format": "moreflow-dataset", "character", "spec_hash"
//         ("0x" + 16 hex digits), "layout" (layout_to_json), "stats" (FeatureStats::to_json),
//         "stats_from" (a split part name), "raw_track": {"kind": "none"|"bvh-channels"|"qpos",
//         "columns": [...]}, "split": {"source", "target", "eval", "method"}, "provenance"}
//   CLIP  (once per clip, in clip order) str name, str category, f64 fps, u32 frames T, u32 dim D,
//         f32 features [T, D] row-major, u32 raw width W (0: no raw track), f64 raw [T, W]
//   (str = u32 byte length + bytes; sections with other tags are skipped by this reader)
// docs/datasets.md describes the format and the tools around it.
//
// Loading checks the framing (truncated, corrupt, wrong version), then the content (META
// first and once, every clip's D equals the layout's, names unique, split lists disjoint), then
// the expected spec hash when given; each failure throws DatasetError naming the file.
//
// Not here: IK retargeting (the prepare command builds target datasets with DatasetBuilder),
// splits and category lists (splits.h), .npz export (npz.h; export_dataset_npz below).
#pragma once
#include <cstdint>
#include <cstdio>
#include <functional>
#include <map>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/tensor.h"
#include "kinematics/character/character.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/character/spec.h"
#include "kinematics/dataset/splits.h"

namespace mf::kin {

constexpr uint32_t kDatasetFormatVersion = 1;
constexpr char kDatasetMagic[9] = "MFDSET01";

class DatasetError : public std::runtime_error {
 public:
  enum class Kind {
    Io,                  // cannot open / read / write / rename
    NotADataset,         // bad magic
    UnsupportedVersion,
    Truncated,           // ends before the length its header states
    Corrupt,             // checksum mismatch, trailing bytes, malformed content
    Mismatch,            // made for another character (spec hash or feature layout differ)
  };
  DatasetError(Kind kind, const std::string& message) : std::runtime_error(message), kind_(kind) {}
  Kind kind() const { return kind_; }

 private:
  Kind kind_;
};
const char* dataset_error_kind_name(DatasetError::Kind kind);

// XXH3-64 of the spec's canonical JSON (spec.document dumped with sorted keys, no spaces):
// formatting or key order in the file do not change it; any value does.
uint64_t character_spec_hash(const CharacterSpec& spec);

// The feature layout as JSON (every offset and the names) and back; from_json throws
// std::runtime_error("<origin>: layout field '...': ...").
nlohmann::json layout_to_json(const FeatureLayout& layout);
FeatureLayout layout_from_json(const nlohmann::json& j, const std::string& origin);

// How a clip's raw pose track is laid out; one layout for the whole dataset.
enum class RawTrackKind { None, BvhChannels, Qpos };
const char* raw_track_kind_name(RawTrackKind kind);  // "none", "bvh-channels", "qpos"
struct RawTrackLayout {
  RawTrackKind kind = RawTrackKind::None;
  // [W] column names: "<joint>.<channel>" ("Hips.Xposition") for BVH channels, the qpos CSV
  // names (qpos_csv.h: "root_x", ..., "<joint>") for qpos.
  std::vector<std::string> columns;
  int width() const { return static_cast<int>(columns.size()); }
};
// The raw layout a character's clips have: its frame rows (Character::motion_row_columns), BVH
// channels for a character whose motion files are BVH, qpos columns for qpos CSV ones.
RawTrackLayout raw_track_layout_of(const Character& character);

struct DatasetClip {
  std::string name;                // unique within the dataset
  std::string category;            // "locomotion", "upper-body", ... ("" = untagged)
  double fps = 30.0;
  Tensor features;                 // [T, D] float32, not normalised, contiguous
  std::vector<double> raw;         // [T, W] row-major (BVH: degrees and file units; qpos: MuJoCo's), or empty
  int num_frames() const { return features.defined() ? static_cast<int>(features.size(0)) : 0; }
  double seconds() const { return num_frames() / fps; }  // T / fps: the time the frames cover
  bool has_raw() const { return !raw.empty(); }
};

// A window's origin: clip index and first frame.
struct WindowRef {
  int clip = 0;
  int start = 0;
};
struct DatasetWindows {
  Tensor data;                  // [N, D, window] normalised ((x - mean) / std), channel-first as the conv tokenizer eats it
  std::vector<WindowRef> refs;  // [N]
};

class Dataset {
 public:
  // Writes the file atomically (binary_io.h). Throws DatasetError(Io) naming the file.
  void save(const std::string& path) const;
  // Reads and verifies a file (see the header comment); with `expected_spec_hash`, a dataset
  // made for another spec throws DatasetError(Mismatch) naming both hashes and the character.
  static Dataset load(const std::string& path, std::optional<uint64_t> expected_spec_hash = std::nullopt);
  // Loads and checks it belongs to `character`: spec hash, then the layout's names.
  static Dataset load_for_character(const std::string& path, const LoadedCharacter& character);

  const std::string& character() const { return character_; }
  uint64_t spec_hash() const { return spec_hash_; }
  const FeatureLayout& layout() const { return layout_; }
  const FeatureStats& stats() const { return stats_; }
  SplitPart stats_from() const { return stats_from_; }  // the clips the stats were computed on
  const RawTrackLayout& raw_layout() const { return raw_layout_; }
  const std::vector<DatasetClip>& clips() const { return clips_; }
  // The split as recorded. Its lists may name clips this dataset does not hold (a target
  // character's dataset records the human source list without those clips).
  const DatasetSplit& split() const { return split_; }
  const nlohmann::json& provenance() const { return provenance_; }  // free-form: tool, inputs, options
  const std::string& source_path() const { return source_path_; }  // the file it was loaded from ("" if built)

  int find_clip(const std::string& name) const;  // -1 if absent
  SplitPart part_of(int clip) const;             // Source, Target, Eval or Unassigned
  // Clip indices in clip order that belong to `part` and, when `category` is not empty, carry
  // that tag.
  std::vector<int> clip_indices(SplitPart part, const std::string& category = "") const;
  // Every window of `window` frames, starts 0, stride, 2 stride... (window_starts) of every clip
  // in clip_indices(part, category), in clip order, normalised with stats(). Clips shorter than
  // a window contribute none. Memory: N * D * window floats. Parallel over windows (the result
  // does not depend on the thread count). Throws std::invalid_argument for window or stride < 1.
  DatasetWindows windows(SplitPart part, int window = 32, int stride = 1, const std::string& category = "") const;

  int64_t total_frames(SplitPart part = SplitPart::All, const std::string& category = "") const;
  std::vector<std::string> categories() const;  // distinct tags in sorted order ("" included if present)

 private:
  friend class DatasetBuilder;
  void rebuild_index();  // clip_index_ and clip_part_ from clips_ and split_
  std::string character_;
  uint64_t spec_hash_ = 0;
  FeatureLayout layout_;
  FeatureStats stats_;
  SplitPart stats_from_ = SplitPart::Train;
  RawTrackLayout raw_layout_;
  std::vector<DatasetClip> clips_;
  DatasetSplit split_;
  nlohmann::json provenance_ = nlohmann::json::object();
  std::string source_path_;
  std::map<std::string, int> clip_index_;  // name -> clip
  std::vector<SplitPart> clip_part_;       // [clips] Source, Target, Eval or Unassigned
};

// Collects clips and makes a Dataset. Not thread-safe: add clips from one thread, in a fixed
// order (the order is the dataset's clip order).
class DatasetBuilder {
 public:
  DatasetBuilder(std::string character, uint64_t spec_hash, FeatureLayout layout, RawTrackLayout raw = {});
  // Name, spec hash, layout and raw layout of a loaded character.
  explicit DatasetBuilder(const LoadedCharacter& character);

  // Adds a clip. `features` [T, D] with D = layout.dim, T >= 1, every value finite; `raw` empty
  // or [T, W] with W = the raw layout's width. Throws std::invalid_argument
  // ("DatasetBuilder::add_clip: clip 'x': ...") for a duplicate or empty name, fps <= 0, a
  // wrong shape, a non-finite value (naming frame and channel), or a raw track of the wrong size.
  void add_clip(const std::string& name, const std::string& category, double fps, const Tensor& features,
                std::vector<double> raw = {});
  // Records the split (validated: disjoint lists). Names need not all be clips of this dataset.
  void set_split(DatasetSplit split);
  void set_provenance(nlohmann::json provenance) { provenance_ = std::move(provenance); }
  int num_clips() const { return static_cast<int>(ds_.clips().size()); }

  // The dataset with stats (compute_feature_stats, channels with std < min_std get 1) over the
  // clips of `stats_from` (Train: every clip not held out for eval). Throws
  // std::invalid_argument when that part has no clips. The builder is left empty.
  Dataset finish(SplitPart stats_from = SplitPart::Train, double min_std = 1e-3);

 private:
  Dataset ds_;
  DatasetSplit split_;
  nlohmann::json provenance_ = nlohmann::json::object();
};

// --- skeleton characters straight from BVH files (no IK) ---

struct SkeletonDatasetOptions {
  double fps = 30.0;                  // resample every clip to this rate unless within 1e-6 of it (0: keep each clip's own)
  CategoryTable categories;           // clip name -> tag (read_category_csv)
  std::string default_category;       // for clips the table lacks
  bool require_category = false;      // throw for a clip the table lacks instead
  SplitRequest split;                 // how to split (parse_split_option); None: no split
  SplitPart stats_from = SplitPart::Train;
  bool keep_raw = true;               // store the BVH channel values (at the resampled rate)
  // Called after each clip (from the calling thread, in clip order); may be empty.
  std::function<void(int done, int total, const std::string& clip)> progress;
};

// Builds a dataset for a skeleton character (human, half-human, ...) from BVH clips of its
// skeleton: for each file, motion_from_bvh, resample to options.fps, encode_motion, raw track =
// motion_to_bvh of the resampled motion. Clip names are file stems (must be unique). Files are
// read and encoded in parallel; the result does not depend on the thread count. Throws
// std::invalid_argument if the character is not a SkeletonCharacter or a name repeats, and
// lets BvhError (naming the file) through.
Dataset build_skeleton_dataset(const LoadedCharacter& character, const std::vector<std::string>& bvh_files,
                               const SkeletonDatasetOptions& options = {});

// Motion files from a folder (recursively, sorted by path, files ending in `extension`), a
// list file (one path per line, relative to the list's folder; '#' comments), or one file.
// Throws std::runtime_error naming the path when nothing is found.
std::vector<std::string> collect_motion_files(const std::string& dir_list_or_file, const std::string& extension = ".bvh");

// The clip's motion rebuilt from its raw track (Character::motion_from_rows, MotionRows::RawTrack:
// BVH channels through the character's skeleton, qpos rows through the MJCF pose map). Throws
// std::invalid_argument when the clip has no raw track or the character's raw layout differs.
Motion motion_from_raw_track(const Character& character, const Dataset& dataset, int clip);

// --- summaries and export ---

// True when `path` is a file starting with the dataset magic (cheap; does not verify it).
bool looks_like_dataset_file(const std::string& path);
// Loads `path` and prints: character and spec hash, clips / frames / seconds per category and
// split part, the raw track, the layout's blocks, stats ranges per block (every channel's mean
// and std when `all`). Throws DatasetError like Dataset::load.
void print_dataset_summary(const std::string& path, std::FILE* out, bool all = false);
void print_dataset_summary(const Dataset& dataset, std::FILE* out, bool all = false);
// The same summary as text, for `moreflow inspect DATASET` (throws DatasetError like load).
std::string describe_dataset_file(const std::string& path, bool all = false);

struct NpzExportOptions {
  bool compress = true;        // DEFLATE members (np.savez_compressed); false: stored (np.savez)
  bool include_raw = true;     // raw/<clip> arrays
  SplitPart part = SplitPart::All;
  std::string category;        // "" = every category
};
// Writes the dataset as NumPy .npz (npz.h): "clips/<name>" float32 [T, D] (not normalised),
// "raw/<name>" float64 [T, W], "layout_names" [D], "mean"/"std" float64 [D], per clip
// "clip_names", "clip_categories", "clip_split", "clip_fps", "clip_frames", "split_source" /
// "split_target" / "split_eval", "raw_columns", and "meta" (the META JSON as one string).
// Returns the number of clips written.
int export_dataset_npz(const Dataset& dataset, const std::string& path, const NpzExportOptions& options = {});

}  // namespace mf::kin
