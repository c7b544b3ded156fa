// Dataset files: builder, writer, verifying reader, windows, skeleton datasets from BVH,
// summaries and .npz export (format in dataset.h).
#include "kinematics/dataset/dataset.h"

#include <xxhash.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <set>

#include "core/parallel.h"
#include "core/binary_io.h"
#include "kinematics/formats/npz.h"
#include "kinematics/dataset/resample.h"

namespace mf::kin {

namespace {

namespace fs = std::filesystem;
using Kind = DatasetError::Kind;

const uint32_t kTagMeta = io::section_tag("META");
const uint32_t kTagClip = io::section_tag("CLIP");

std::string label_of(const std::string& path) { return "dataset '" + path + "'"; }

[[noreturn]] void fail(Kind kind, const std::string& path, const std::string& what) {
  throw DatasetError(kind, label_of(path) + ": " + what);
}

// Framing errors carry the label already; only the kind changes.
[[noreturn]] void rethrow_framed(const io::FramedFileError& e) {
  using F = io::FramedFileError::Kind;
  Kind k = Kind::Corrupt;
  switch (e.kind()) {
    case F::Io: k = Kind::Io; break;
    case F::BadMagic: k = Kind::NotADataset; break;
    case F::UnsupportedVersion: k = Kind::UnsupportedVersion; break;
    case F::Truncated: k = Kind::Truncated; break;
    case F::Corrupt: k = Kind::Corrupt; break;
  }
  throw DatasetError(k, e.what());
}

std::optional<uint64_t> parse_hex64(const std::string& s) {
  if (s.size() != 18 || s[0] != '0' || s[1] != 'x') return std::nullopt;
  uint64_t v = 0;
  for (size_t i = 2; i < s.size(); ++i) {
    const char c = s[i];
    int d;
    if (c >= '0' && c <= '9') d = c - '0';
    else if (c >= 'a' && c <= 'f') d = c - 'a' + 10;
    else return std::nullopt;
    v = (v << 4) | static_cast<uint64_t>(d);
  }
  return v;
}

std::optional<RawTrackKind> parse_raw_kind(const std::string& s) {
  for (RawTrackKind k : {RawTrackKind::None, RawTrackKind::BvhChannels, RawTrackKind::Qpos})
    if (s == raw_track_kind_name(k)) return k;
  return std::nullopt;
}

nlohmann::json split_to_json(const DatasetSplit& s) {
  return {{"source", s.source}, {"target", s.target}, {"eval", s.eval}, {"method", s.method}};
}

// The META document of a dataset (also exported into .npz files as "meta").
nlohmann::json meta_json(const Dataset& d) {
  nlohmann::json j;
  j["format"] = "moreflow-dataset";
  j["version"] = kDatasetFormatVersion;
  j["character"] = d.character();
  j["spec_hash"] = io::hex64(d.spec_hash());
  j["layout"] = layout_to_json(d.layout());
  j["stats"] = d.stats().to_json(nullptr);
  j["stats_from"] = split_part_name(d.stats_from());
  j["raw_track"] = {{"kind", raw_track_kind_name(d.raw_layout().kind)}, {"columns", d.raw_layout().columns}};
  j["split"] = split_to_json(d.split());
  j["provenance"] = d.provenance();
  j["num_clips"] = d.clips().size();
  return j;
}

// Throws naming the clip, frame and column when v [rows, cols] holds a NaN or an infinity; `unit`
// is what a column is called in the message ("channel" of the features, "column" of a raw track).
template <class T>
void check_finite(const std::string& fn, const std::string& clip, const T* v, int64_t rows, int64_t cols,
                  const char* what, const char* unit) {
  for (int64_t t = 0; t < rows; ++t)
    for (int64_t c = 0; c < cols; ++c)
      if (!std::isfinite(v[t * cols + c]))
        throw std::invalid_argument(fn + ": clip '" + clip + "': " + what + " frame " + std::to_string(t) + " " + unit +
                                    " " + std::to_string(c) + " is " + std::to_string(v[t * cols + c]) +
                                    " (must be finite)");
}

}  // namespace

const char* dataset_error_kind_name(DatasetError::Kind kind) {
  switch (kind) {
    case Kind::Io: return "io";
    case Kind::NotADataset: return "not-a-dataset";
    case Kind::UnsupportedVersion: return "unsupported-version";
    case Kind::Truncated: return "truncated";
    case Kind::Corrupt: return "corrupt";
    case Kind::Mismatch: return "mismatch";
  }
  return "?";
}

uint64_t character_spec_hash(const CharacterSpec& spec) {
  const std::string canonical = spec.document.dump();  // std::map objects: keys sorted
  return XXH3_64bits(canonical.data(), canonical.size());
}

// --- layout JSON ---

nlohmann::json layout_to_json(const FeatureLayout& L) {
  return {{"dim", L.dim},
          {"num_bodies", L.num_bodies},
          {"position_offset", L.position_offset},
          {"root_tilt_offset", L.root_tilt_offset},
          {"joint_offset", L.joint_offset},
          {"joint_width", L.joint_width},
          {"rotation_offset", L.rotation_offset},
          {"rotation_count", L.rotation_count},
          {"root_velocity_offset", L.root_velocity_offset},
          {"yaw_rate_offset", L.yaw_rate_offset},
          {"root_height_offset", L.root_height_offset},
          {"contact_offset", L.contact_offset},
          {"contact_count", L.contact_count},
          {"names", L.names}};
}

FeatureLayout layout_from_json(const nlohmann::json& j, const std::string& origin) {
  FeatureLayout L;
  const char* field = "";
  try {
    auto get = [&](const char* name, int& dst) {
      field = name;
      dst = j.at(name).get<int>();
    };
    get("dim", L.dim);
    get("num_bodies", L.num_bodies);
    get("position_offset", L.position_offset);
    get("root_tilt_offset", L.root_tilt_offset);
    get("rotation_offset", L.rotation_offset);
    get("rotation_count", L.rotation_count);
    get("root_velocity_offset", L.root_velocity_offset);
    get("yaw_rate_offset", L.yaw_rate_offset);
    get("root_height_offset", L.root_height_offset);
    get("contact_offset", L.contact_offset);
    get("contact_count", L.contact_count);
    field = "joint_offset";
    L.joint_offset = j.at("joint_offset").get<std::vector<int>>();
    field = "joint_width";
    L.joint_width = j.at("joint_width").get<std::vector<int>>();
    field = "names";
    L.names = j.at("names").get<std::vector<std::string>>();
  } catch (const nlohmann::json::exception& e) {
    throw std::runtime_error(origin + ": layout field '" + field + "': " + e.what());
  }
  if (L.dim < 0 || static_cast<int>(L.names.size()) != L.dim)
    throw std::runtime_error(origin + ": layout field 'names': " + std::to_string(L.names.size()) + " names for dim " +
                             std::to_string(L.dim));
  if (L.joint_offset.size() != L.joint_width.size())
    throw std::runtime_error(origin + ": layout field 'joint_width': length differs from 'joint_offset'");
  return L;
}

// --- raw tracks ---

const char* raw_track_kind_name(RawTrackKind kind) {
  switch (kind) {
    case RawTrackKind::None: return "none";
    case RawTrackKind::BvhChannels: return "bvh-channels";
    case RawTrackKind::Qpos: return "qpos";
  }
  return "?";
}

RawTrackLayout raw_track_layout_of(const Character& character) {
  RawTrackLayout r;
  r.kind = character.motion_file_format() == MotionFileFormat::Bvh ? RawTrackKind::BvhChannels : RawTrackKind::Qpos;
  r.columns = character.motion_row_columns();
  return r;
}

// --- Dataset ---

void Dataset::rebuild_index() {
  clip_index_.clear();
  for (size_t i = 0; i < clips_.size(); ++i) clip_index_.emplace(clips_[i].name, static_cast<int>(i));
  clip_part_.assign(clips_.size(), SplitPart::Unassigned);
  auto mark = [&](const std::vector<std::string>& names, SplitPart part) {
    for (const std::string& n : names)
      if (auto it = clip_index_.find(n); it != clip_index_.end()) clip_part_[it->second] = part;
  };
  mark(split_.source, SplitPart::Source);
  mark(split_.target, SplitPart::Target);
  mark(split_.eval, SplitPart::Eval);
}

int Dataset::find_clip(const std::string& name) const {
  auto it = clip_index_.find(name);
  return it == clip_index_.end() ? -1 : it->second;
}

SplitPart Dataset::part_of(int clip) const { return clip_part_.at(static_cast<size_t>(clip)); }

std::vector<int> Dataset::clip_indices(SplitPart part, const std::string& category) const {
  std::vector<int> out;
  for (size_t i = 0; i < clips_.size(); ++i) {
    const SplitPart p = clip_part_[i];
    const bool in = part == SplitPart::All || p == part || (part == SplitPart::Train && p != SplitPart::Eval);
    if (in && (category.empty() || clips_[i].category == category)) out.push_back(static_cast<int>(i));
  }
  return out;
}

int64_t Dataset::total_frames(SplitPart part, const std::string& category) const {
  int64_t n = 0;
  for (int i : clip_indices(part, category)) n += clips_[i].num_frames();
  return n;
}

std::vector<std::string> Dataset::categories() const {
  std::set<std::string> s;
  for (const DatasetClip& c : clips_) s.insert(c.category);
  return {s.begin(), s.end()};
}

// out[n, d, t] = (x_clip[start_n + t, d] - mean[d]) / std[d]
DatasetWindows Dataset::windows(SplitPart part, int window, int stride, const std::string& category) const {
  if (window < 1 || stride < 1)
    throw std::invalid_argument("Dataset::windows: window and stride must be >= 1 (got " + std::to_string(window) + ", " +
                                std::to_string(stride) + ")");
  DatasetWindows w;
  for (int c : clip_indices(part, category))
    for (int s : window_starts(clips_[c].num_frames(), window, stride)) w.refs.push_back({c, s});
  const int64_t N = static_cast<int64_t>(w.refs.size()), D = layout_.dim, W = window;
  w.data = Tensor::empty(Shape{N, D, W});
  if (N == 0 || D == 0) return w;
  if (stats_.mean.size() != static_cast<size_t>(D) || stats_.std.size() != static_cast<size_t>(D))
    throw std::logic_error("Dataset::windows: stats do not match the layout");
  const double* mean = stats_.mean.data();
  const double* sd = stats_.std.data();
  float* out = w.data.data();
  const WindowRef* refs = w.refs.data();
  const DatasetClip* clips = clips_.data();
#pragma omp parallel for schedule(static) if (worth_parallel(N * D * W))
  for (int64_t n = 0; n < N; ++n) {
    const float* x = clips[refs[n].clip].features.data() + static_cast<int64_t>(refs[n].start) * D;  // [W, D] rows
    float* o = out + n * D * W;                                                                    // [D, W]
    for (int64_t d = 0; d < D; ++d)
      for (int64_t t = 0; t < W; ++t)
        o[d * W + t] = static_cast<float>((static_cast<double>(x[t * D + d]) - mean[d]) / sd[d]);
  }
  return w;
}

void Dataset::save(const std::string& path) const {
  const std::string meta = meta_json(*this).dump();
  auto body = [&](io::ByteSink& out) {
    io::write_section(out, kTagMeta, [&](io::ByteSink& o) { o.bytes(meta); });
    for (const DatasetClip& c : clips_) {
      io::write_section(out, kTagClip, [&](io::ByteSink& o) {
        const int64_t T = c.num_frames(), D = layout_.dim;
        o.str(c.name);
        o.str(c.category);
        o.f64(c.fps);
        o.u32(static_cast<uint32_t>(T));
        o.u32(static_cast<uint32_t>(D));
        o.write(c.features.data(), sizeof(float) * static_cast<size_t>(T * D));
        const uint32_t width = c.has_raw() ? static_cast<uint32_t>(raw_layout_.width()) : 0;
        o.u32(width);
        if (width) o.write(c.raw.data(), sizeof(double) * c.raw.size());
      });
    }
  };
  try {
    io::write_framed_file(path, kDatasetMagic, kDatasetFormatVersion, body, label_of(path));
  } catch (const io::FramedFileError& e) {
    rethrow_framed(e);
  }
}

Dataset Dataset::load(const std::string& path, std::optional<uint64_t> expected_spec_hash) {
  io::FramedFile file;
  try {
    file = io::read_framed_file(path, kDatasetMagic, kDatasetFormatVersion, kDatasetFormatVersion, label_of(path));
  } catch (const io::FramedFileError& e) {
    rethrow_framed(e);
  }
  Dataset d;
  d.source_path_ = path;
  try {
    io::ByteReader body(file.bytes.data(), file.body_begin(), file.body_end(), label_of(path));
    bool have_meta = false;
    size_t expected_clips = 0;
    while (!body.at_end()) {
      io::Section sec = io::next_section(body);
      io::ByteReader& r = sec.payload;
      const std::string where = "section " + io::section_tag_name(sec.tag) + " at offset " + std::to_string(sec.offset);
      if (sec.tag == kTagMeta) {
        if (have_meta) r.fail("a second META " + where);
        have_meta = true;
        const uint64_t text_bytes = r.remaining();
        const char* text = r.take(text_bytes, where);
        nlohmann::json j;
        try {
          j = nlohmann::json::parse(text, text + text_bytes);
        } catch (const std::exception& e) {
          r.fail("META JSON does not parse: " + std::string(e.what()));
        }
        const char* field = "format";
        try {
          if (j.at("format").get<std::string>() != "moreflow-dataset") r.fail("META field 'format' is not \"moreflow-dataset\"");
          field = "character";
          d.character_ = j.at("character").get<std::string>();
          field = "spec_hash";
          const auto h = parse_hex64(j.at("spec_hash").get<std::string>());
          if (!h) r.fail("META field 'spec_hash' is not \"0x\" and 16 hex digits");
          d.spec_hash_ = *h;
          field = "layout";
          d.layout_ = layout_from_json(j.at("layout"), label_of(path));
          field = "stats";
          d.stats_ = FeatureStats::from_json(j.at("stats"), label_of(path) + ": META field 'stats'");
          field = "stats_from";
          d.stats_from_ = parse_split_part(j.at("stats_from").get<std::string>());
          field = "raw_track";
          const auto kind = parse_raw_kind(j.at("raw_track").at("kind").get<std::string>());
          if (!kind) r.fail("META field 'raw_track.kind' is unknown");
          d.raw_layout_.kind = *kind;
          d.raw_layout_.columns = j.at("raw_track").at("columns").get<std::vector<std::string>>();
          field = "split";
          const nlohmann::json& s = j.at("split");
          d.split_.source = s.at("source").get<std::vector<std::string>>();
          d.split_.target = s.at("target").get<std::vector<std::string>>();
          d.split_.eval = s.at("eval").get<std::vector<std::string>>();
          d.split_.method = s.value("method", nlohmann::json::object());
          field = "provenance";
          d.provenance_ = j.value("provenance", nlohmann::json::object());
          field = "num_clips";
          expected_clips = j.at("num_clips").get<size_t>();
        } catch (const io::FramedFileError&) {
          throw;
        } catch (const std::exception& e) {  // nlohmann's type errors, layout / stats / split part parsers
          r.fail("META field '" + std::string(field) + "': " + e.what());
        }
        if (d.stats_.mean.size() != static_cast<size_t>(d.layout_.dim))
          r.fail("META: stats have " + std::to_string(d.stats_.mean.size()) + " channels, the layout " +
                 std::to_string(d.layout_.dim));
        try {
          validate_split(d.split_, label_of(path));
        } catch (const std::invalid_argument& e) {
          r.fail(std::string("META split: ") + e.what());
        }
      } else if (sec.tag == kTagClip) {
        if (!have_meta) r.fail(where + " comes before the META section");
        DatasetClip c;
        c.name = r.str(where + " clip name");
        const std::string what = "clip '" + c.name + "' (" + where + ")";
        c.category = r.str(what + " category");
        c.fps = r.f64(what + " fps");
        const uint32_t T = r.u32(what + " frame count");
        const uint32_t D = r.u32(what + " feature dim");
        if (c.name.empty()) r.fail(where + ": empty clip name");
        if (!(c.fps > 0) || !std::isfinite(c.fps)) r.fail(what + ": fps " + std::to_string(c.fps));
        if (static_cast<int>(D) != d.layout_.dim)
          r.fail(what + " has " + std::to_string(D) + " features per frame, the layout " + std::to_string(d.layout_.dim));
        if (T == 0) r.fail(what + " has no frames");
        const uint64_t feature_bytes = uint64_t{T} * D * sizeof(float);
        const char* fp = r.take(feature_bytes, what + " features");
        c.features = Tensor::empty(Shape{static_cast<int64_t>(T), static_cast<int64_t>(D)});
        std::memcpy(c.features.data(), fp, feature_bytes);
        const uint32_t width = r.u32(what + " raw width");
        if (width != 0) {
          if (static_cast<int>(width) != d.raw_layout_.width())
            r.fail(what + " has a raw track of width " + std::to_string(width) + ", the dataset's raw layout " +
                   std::to_string(d.raw_layout_.width()));
          const uint64_t n = uint64_t{T} * width;
          const char* rp = r.take(n * sizeof(double), what + " raw track");
          c.raw.resize(n);
          std::memcpy(c.raw.data(), rp, n * sizeof(double));
        }
        if (!r.at_end())
          r.fail(what + ": " + std::to_string(r.remaining()) + " bytes left over at the end of its section");
        if (d.clip_index_.count(c.name)) r.fail("clip '" + c.name + "' appears twice");
        d.clip_index_.emplace(c.name, static_cast<int>(d.clips_.size()));
        d.clips_.push_back(std::move(c));
      }
      // Other tags: sections a later writer added; skipped.
    }
    if (!have_meta) body.fail("no META section");
    if (d.clips_.size() != expected_clips)
      body.fail("META says " + std::to_string(expected_clips) + " clips, the file holds " + std::to_string(d.clips_.size()));
  } catch (const io::FramedFileError& e) {
    rethrow_framed(e);
  }
  d.rebuild_index();
  if (expected_spec_hash && *expected_spec_hash != d.spec_hash_)
    fail(Kind::Mismatch, path, "made for character '" + d.character_ + "' with spec hash " + io::hex64(d.spec_hash_) +
                                   ", expected spec hash " + io::hex64(*expected_spec_hash) +
                                   " (the character spec changed, or this is another character's dataset)");
  return d;
}

Dataset Dataset::load_for_character(const std::string& path, const LoadedCharacter& lc) {
  Dataset d;
  try {
    d = load(path, character_spec_hash(lc.spec));
  } catch (const DatasetError& e) {
    if (e.kind() != Kind::Mismatch) throw;
    throw DatasetError(Kind::Mismatch, std::string(e.what()) + "; expected character '" + lc.character->name() + "' (" +
                                           lc.spec.origin() + ")");
  }
  const FeatureLayout want = make_feature_layout(*lc.character);
  if (want.names != d.layout_.names) {
    size_t i = 0;
    while (i < want.names.size() && i < d.layout_.names.size() && want.names[i] == d.layout_.names[i]) ++i;
    fail(Kind::Mismatch, path, "feature layout differs from character '" + lc.character->name() + "' at channel " +
                                   std::to_string(i) + " ('" + (i < d.layout_.names.size() ? d.layout_.names[i] : "<end>") +
                                   "' in the file, '" + (i < want.names.size() ? want.names[i] : "<end>") +
                                   "' for the character); rebuild the dataset");
  }
  return d;
}

// --- DatasetBuilder ---

DatasetBuilder::DatasetBuilder(std::string character, uint64_t spec_hash, FeatureLayout layout, RawTrackLayout raw) {
  ds_.character_ = std::move(character);
  ds_.spec_hash_ = spec_hash;
  ds_.layout_ = std::move(layout);
  ds_.raw_layout_ = std::move(raw);
  if (static_cast<int>(ds_.layout_.names.size()) != ds_.layout_.dim)
    throw std::invalid_argument("DatasetBuilder: layout has " + std::to_string(ds_.layout_.names.size()) +
                                " names for dim " + std::to_string(ds_.layout_.dim));
  if (ds_.raw_layout_.kind == RawTrackKind::None && ds_.raw_layout_.width() != 0)
    throw std::invalid_argument("DatasetBuilder: raw track kind 'none' with " + std::to_string(ds_.raw_layout_.width()) +
                                " columns");
}

DatasetBuilder::DatasetBuilder(const LoadedCharacter& lc)
    : DatasetBuilder(lc.character->name(), character_spec_hash(lc.spec), make_feature_layout(*lc.character),
                     raw_track_layout_of(*lc.character)) {}

void DatasetBuilder::add_clip(const std::string& name, const std::string& category, double fps, const Tensor& features,
                              std::vector<double> raw) {
  const std::string fn = "DatasetBuilder::add_clip";
  if (name.empty()) throw std::invalid_argument(fn + ": empty clip name");
  if (ds_.clip_index_.count(name)) throw std::invalid_argument(fn + ": clip '" + name + "' added twice");
  if (!(fps > 0) || !std::isfinite(fps))
    throw std::invalid_argument(fn + ": clip '" + name + "': fps must be positive (got " + std::to_string(fps) + ")");
  const int64_t D = ds_.layout_.dim;
  if (!features.defined() || features.ndim() != 2 || features.size(1) != D || features.size(0) < 1)
    throw std::invalid_argument(fn + ": clip '" + name + "': features must be [T >= 1, " + std::to_string(D) + "] (got " +
                                (features.defined() ? features.shape().str() : std::string("an undefined tensor")) + ")");
  const int64_t T = features.size(0);
  const Tensor c = features.contiguous();
  check_finite(fn, name, c.data(), T, D, "features", "channel");
  const int64_t W = ds_.raw_layout_.width();
  if (!raw.empty()) {
    if (W == 0)
      throw std::invalid_argument(fn + ": clip '" + name + "': a raw track was given, but the dataset's raw layout is '" +
                                  raw_track_kind_name(ds_.raw_layout_.kind) + "' with no columns");
    if (static_cast<int64_t>(raw.size()) != T * W)
      throw std::invalid_argument(fn + ": clip '" + name + "': raw track has " + std::to_string(raw.size()) +
                                  " values, expected [" + std::to_string(T) + ", " + std::to_string(W) + "] = " +
                                  std::to_string(T * W));
    check_finite(fn, name, raw.data(), T, W, "raw track", "column");
  }
  DatasetClip clip;
  clip.name = name;
  clip.category = category;
  clip.fps = fps;
  clip.features = Tensor::from(Shape{T, D}, c.data());  // own copy: later edits to `features` do not reach the dataset
  clip.raw = std::move(raw);
  ds_.clip_index_.emplace(name, static_cast<int>(ds_.clips_.size()));
  ds_.clips_.push_back(std::move(clip));
}

void DatasetBuilder::set_split(DatasetSplit split) {
  validate_split(split, "DatasetBuilder::set_split");
  split_ = std::move(split);
}

Dataset DatasetBuilder::finish(SplitPart stats_from, double min_std) {
  ds_.split_ = split_;
  ds_.provenance_ = provenance_;
  ds_.stats_from_ = stats_from;
  ds_.rebuild_index();
  std::vector<Tensor> chosen;
  for (int i : ds_.clip_indices(stats_from)) chosen.push_back(ds_.clips_[i].features);
  if (chosen.empty())
    throw std::invalid_argument("DatasetBuilder::finish: no clips in split part '" + std::string(split_part_name(stats_from)) +
                                "' to compute the normalisation stats on (" + std::to_string(ds_.clips_.size()) +
                                " clips in all)");
  ds_.stats_ = compute_feature_stats(chosen, min_std);
  Dataset out = std::move(ds_);
  ds_ = Dataset{};
  ds_.character_ = out.character_;
  ds_.spec_hash_ = out.spec_hash_;
  ds_.layout_ = out.layout_;
  ds_.raw_layout_ = out.raw_layout_;
  split_ = DatasetSplit{};
  provenance_ = nlohmann::json::object();
  return out;
}

// --- skeleton datasets ---

Dataset build_skeleton_dataset(const LoadedCharacter& lc, const std::vector<std::string>& files,
                               const SkeletonDatasetOptions& opt) {
  const std::string fn = "build_skeleton_dataset";
  const Character& character = *lc.character;
  if (character.motion_file_format() != MotionFileFormat::Bvh)
    throw std::invalid_argument(fn + ": character '" + lc.character->name() +
                                "' is not a BVH skeleton (MJCF characters need IK: moreflow prepare)");
  if (opt.fps < 0) throw std::invalid_argument(fn + ": fps must be positive, or 0 to keep each clip's own");
  const std::vector<ClipTag> tags = tag_clip_files(fn, files, opt.categories, opt.default_category, opt.require_category);
  if (files.empty()) throw std::invalid_argument(fn + ": no BVH files");

  DatasetBuilder builder(lc);
  struct Encoded {
    double fps = 0;
    Tensor features;
    std::vector<double> raw;
    std::exception_ptr error;
  };
  // Chunks: parallel read + encode, then add and report in clip order from this thread.
  const int64_t total = static_cast<int64_t>(files.size());
  const int64_t chunk = 16;
  std::vector<Encoded> enc(static_cast<size_t>(chunk));
  for (int64_t begin = 0; begin < total; begin += chunk) {
    const int64_t end = std::min(total, begin + chunk);
#pragma omp parallel for schedule(dynamic, 1)
    for (int64_t i = begin; i < end; ++i) {
      Encoded& e = enc[static_cast<size_t>(i - begin)];
      e = Encoded{};
      try {
        Motion m = character.read_motion_file(files[static_cast<size_t>(i)]);
        // A BVH frame time is rounded text (0.0333333): within 1e-6 relative, the clip is at the nominal rate.
        if (opt.fps > 0 && std::fabs(m.fps - opt.fps) > 1e-6 * opt.fps) m = resample_motion(character, m, opt.fps);
        if (opt.fps > 0) m.fps = opt.fps;
        e.fps = m.fps;
        e.features = encode_motion(character, m, lc.contact);
        if (opt.keep_raw) e.raw = character.motion_to_rows(m, MotionRows::RawTrack);
      } catch (...) {
        e.error = std::current_exception();
      }
    }
    for (int64_t i = begin; i < end; ++i) {
      Encoded& e = enc[static_cast<size_t>(i - begin)];
      if (e.error) std::rethrow_exception(e.error);
      const ClipTag& tag = tags[static_cast<size_t>(i)];
      builder.add_clip(tag.name, tag.category, e.fps, e.features, std::move(e.raw));
      e = Encoded{};
      if (opt.progress) opt.progress(static_cast<int>(i + 1), static_cast<int>(total), tag.name);
    }
  }
  builder.set_split(make_split(opt.split, tags));
  builder.set_provenance({{"tool", "build_skeleton_dataset"},
                          {"character_spec", lc.spec.origin()},
                          {"fps", opt.fps},
                          {"num_files", files.size()},
                          {"raw", opt.keep_raw}});
  return builder.finish(opt.stats_from);
}

std::vector<std::string> collect_motion_files(const std::string& input, const std::string& extension) {
  auto lower = [](std::string s) {
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
  };
  const std::string ext = lower(extension);
  std::error_code ec;
  std::vector<std::string> out;
  if (fs::is_directory(input, ec)) {
    for (fs::recursive_directory_iterator it(input, ec), end; !ec && it != end; it.increment(ec))
      if (it->is_regular_file() && lower(it->path().extension().string()) == ext) out.push_back(it->path().string());
    if (ec) throw std::runtime_error(input + ": cannot list the folder: " + ec.message());
    std::sort(out.begin(), out.end());
    if (out.empty()) throw std::runtime_error(input + ": no " + extension + " files in the folder (searched recursively)");
    return out;
  }
  if (!fs::is_regular_file(input, ec)) throw std::runtime_error(input + ": no such file or folder");
  if (lower(fs::path(input).extension().string()) == ext) return {input};
  std::ifstream in(input);
  if (!in) throw std::runtime_error(input + ": cannot open the file list");
  const fs::path base = fs::path(input).parent_path();
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    size_t a = 0, b = line.size();
    while (a < b && std::isspace(static_cast<unsigned char>(line[a]))) ++a;
    while (b > a && std::isspace(static_cast<unsigned char>(line[b - 1]))) --b;
    const std::string t = line.substr(a, b - a);
    if (t.empty() || t[0] == '#') continue;
    fs::path p(t);
    if (p.is_relative()) p = base / p;
    if (!fs::is_regular_file(p, ec))
      throw std::runtime_error(input + ":" + std::to_string(line_no) + ": '" + p.string() + "' is not a file");
    out.push_back(p.string());
  }
  if (out.empty()) throw std::runtime_error(input + ": the file list names no files");
  return out;
}

Motion motion_from_raw_track(const Character& character, const Dataset& d, int clip_index) {
  const std::string fn = "motion_from_raw_track";
  if (clip_index < 0 || clip_index >= static_cast<int>(d.clips().size()))
    throw std::invalid_argument(fn + ": clip index " + std::to_string(clip_index) + " out of range");
  const DatasetClip& c = d.clips()[static_cast<size_t>(clip_index)];
  if (!c.has_raw()) throw std::invalid_argument(fn + ": clip '" + c.name + "' has no raw track");
  const RawTrackLayout want = raw_track_layout_of(character);
  if (want.kind != d.raw_layout().kind || want.columns != d.raw_layout().columns)
    throw std::invalid_argument(fn + ": clip '" + c.name + "': the dataset's raw track (" +
                                raw_track_kind_name(d.raw_layout().kind) + ", " + std::to_string(d.raw_layout().width()) +
                                " columns) does not match character '" + character.name() + "' (" +
                                raw_track_kind_name(want.kind) + ", " + std::to_string(want.width()) + " columns)");
  return character.motion_from_rows(c.raw.data(), c.num_frames(), c.fps, MotionRows::RawTrack,
                                    d.source_path() + ":" + c.name);
}

// --- summaries ---

bool looks_like_dataset_file(const std::string& path) { return io::file_has_magic(path, kDatasetMagic); }

namespace {

void print_block_stats(std::FILE* out, const FeatureStats& s, const char* block, int begin, int end) {
  if (begin >= end) return;
  double mean_lo = s.mean[begin], mean_hi = mean_lo, std_lo = s.std[begin], std_hi = std_lo;
  for (int i = begin; i < end; ++i) {
    mean_lo = std::min(mean_lo, s.mean[i]), mean_hi = std::max(mean_hi, s.mean[i]);
    std_lo = std::min(std_lo, s.std[i]), std_hi = std::max(std_hi, s.std[i]);
  }
  std::fprintf(out, "  %-2s [%4d, %4d)  mean in [%+.4g, %+.4g]  std in [%.4g, %.4g]\n", block, begin, end, mean_lo, mean_hi,
               std_lo, std_hi);
}

}  // namespace

void print_dataset_summary(const std::string& path, std::FILE* out, bool all) {
  print_dataset_summary(Dataset::load(path), out, all);
}

std::string describe_dataset_file(const std::string& path, bool all) {
  const Dataset d = Dataset::load(path);  // throws before any text is produced
  char* buf = nullptr;
  size_t len = 0;
  std::FILE* mem = open_memstream(&buf, &len);
  if (!mem) throw DatasetError(DatasetError::Kind::Io, path + ": describe_dataset_file: cannot open a memory stream");
  try {
    print_dataset_summary(d, mem, all);
  } catch (...) {
    std::fclose(mem);
    std::free(buf);
    throw;
  }
  std::fclose(mem);
  std::string text(buf ? buf : "", len);
  std::free(buf);
  return text;
}

void print_dataset_summary(const Dataset& d, std::FILE* out, bool all) {
  const FeatureLayout& L = d.layout();
  std::fprintf(out, "dataset: %s (format version %u)\n", d.source_path().empty() ? "<in memory>" : d.source_path().c_str(),
               kDatasetFormatVersion);
  std::fprintf(out, "character: %s (spec hash %s)\n", d.character().c_str(), io::hex64(d.spec_hash()).c_str());
  double seconds = 0;
  for (const DatasetClip& c : d.clips()) seconds += c.seconds();
  std::fprintf(out, "clips: %zu, frames: %lld, seconds: %.1f\n", d.clips().size(),
               static_cast<long long>(d.total_frames()), seconds);

  // Clips / frames / seconds by split part and category.
  std::vector<std::string> cats = d.categories();
  std::fprintf(out, "%-34s %7s %9s %9s\n", "split / category", "clips", "frames", "seconds");
  auto row = [&](SplitPart part, const std::string& cat, bool category_row) {
    const std::vector<int> idx = d.clip_indices(part, cat);
    if (idx.empty() && part != SplitPart::All) return;
    int64_t frames = 0;
    double secs = 0;
    for (int i : idx) frames += d.clips()[i].num_frames(), secs += d.clips()[i].seconds();
    std::string label = std::string(split_part_name(part));
    if (category_row) label = "  " + label + " / " + (cat.empty() ? "(untagged)" : cat);
    std::fprintf(out, "  %-32s %7zu %9lld %9.1f\n", label.c_str(), idx.size(), static_cast<long long>(frames), secs);
  };
  for (SplitPart part : {SplitPart::Source, SplitPart::Target, SplitPart::Eval, SplitPart::Unassigned, SplitPart::All}) {
    if (d.clip_indices(part).empty() && part != SplitPart::All) continue;
    if (cats.size() > 1 || (cats.size() == 1 && !cats[0].empty()))
      for (const std::string& c : cats) {
        if (c.empty()) {
          // clip_indices treats "" as "any category": count untagged clips by hand.
          const std::vector<int> idx = d.clip_indices(part);
          int64_t frames = 0;
          double secs = 0;
          size_t n = 0;
          for (int i : idx)
            if (d.clips()[i].category.empty()) ++n, frames += d.clips()[i].num_frames(), secs += d.clips()[i].seconds();
          if (n)
            std::fprintf(out, "  %-32s %7zu %9lld %9.1f\n", ("  " + std::string(split_part_name(part)) + " / (untagged)").c_str(),
                         n, static_cast<long long>(frames), secs);
        } else {
          row(part, c, true);
        }
      }
    row(part, "", false);
  }
  const DatasetSplit& s = d.split();
  const size_t listed = s.source.size() + s.target.size() + s.eval.size();
  size_t present = 0;
  for (const auto* list : {&s.source, &s.target, &s.eval})
    for (const std::string& n : *list) present += d.find_clip(n) >= 0;
  std::fprintf(out, "split: %s; lists: source %zu, target %zu, eval %zu (%zu of %zu listed clips are in this file)\n",
               s.method.empty() ? "none" : s.method.dump().c_str(), s.source.size(), s.target.size(), s.eval.size(), present,
               listed);
  std::fprintf(out, "raw track: %s, %d columns, %zu of %zu clips have one\n", raw_track_kind_name(d.raw_layout().kind),
               d.raw_layout().width(),
               static_cast<size_t>(std::count_if(d.clips().begin(), d.clips().end(), [](const DatasetClip& c) { return c.has_raw(); })),
               d.clips().size());
  std::fprintf(out, "feature layout: %d channels per frame (%d bodies)\n", L.dim, L.num_bodies);
  std::fprintf(out, "  p  [%4d, %4d)  body positions relative to the root, heading frame\n", L.position_offset,
               L.root_tilt_offset);
  std::fprintf(out, "  r  [%4d, %4d)  root tilt 6-D, then per joint 6-D (ball) or angle (hinge/slide)\n", L.rotation_offset,
               L.rotation_offset + L.rotation_count);
  std::fprintf(out, "  v  [%4d, %4d)  vx vy vz, yaw rate, root height\n", L.root_velocity_offset, L.root_height_offset + 1);
  std::fprintf(out, "  c  [%4d, %4d)  foot contacts\n", L.contact_offset, L.contact_offset + L.contact_count);
  std::fprintf(out, "normalisation stats (computed on the '%s' clips):\n", split_part_name(d.stats_from()));
  const FeatureStats& st = d.stats();
  if (static_cast<int>(st.mean.size()) == L.dim && L.dim > 0) {
    print_block_stats(out, st, "p", L.position_offset, L.root_tilt_offset);
    print_block_stats(out, st, "r", L.rotation_offset, L.rotation_offset + L.rotation_count);
    print_block_stats(out, st, "v", L.root_velocity_offset, L.root_height_offset + 1);
    print_block_stats(out, st, "c", L.contact_offset, L.contact_offset + L.contact_count);
    if (all)
      for (int i = 0; i < L.dim; ++i)
        std::fprintf(out, "    %4d  %-32s mean %+.6g  std %.6g\n", i, L.names[i].c_str(), st.mean[i], st.std[i]);
  }
  if (!d.provenance().empty()) std::fprintf(out, "provenance: %s\n", d.provenance().dump().c_str());
}

// --- .npz export ---

int export_dataset_npz(const Dataset& d, const std::string& path, const NpzExportOptions& opt) {
  const std::vector<int> idx = d.clip_indices(opt.part, opt.category);
  NpzWriter w(path, opt.compress);
  const int64_t D = d.layout().dim;
  std::vector<std::string> names, categories, parts;
  std::vector<double> fps;
  std::vector<int64_t> frames;
  for (int i : idx) {
    const DatasetClip& c = d.clips()[static_cast<size_t>(i)];
    w.add("clips/" + c.name, c.features.data(), {c.num_frames(), D});
    if (opt.include_raw && c.has_raw()) w.add("raw/" + c.name, c.raw.data(), {c.num_frames(), d.raw_layout().width()});
    names.push_back(c.name);
    categories.push_back(c.category);
    parts.push_back(split_part_name(d.part_of(i)));
    fps.push_back(c.fps);
    frames.push_back(c.num_frames());
  }
  const int64_t n = static_cast<int64_t>(idx.size());
  w.add_strings("layout_names", d.layout().names);
  w.add("mean", d.stats().mean.data(), {D});
  w.add("std", d.stats().std.data(), {D});
  w.add_strings("clip_names", names);
  w.add_strings("clip_categories", categories);
  w.add_strings("clip_split", parts);
  w.add("clip_fps", fps.data(), {n});
  w.add("clip_frames", frames.data(), {n});
  w.add_strings("split_source", d.split().source);
  w.add_strings("split_target", d.split().target);
  w.add_strings("split_eval", d.split().eval);
  w.add_strings("raw_columns", d.raw_layout().columns);
  w.add_string("meta", meta_json(d).dump());
  w.finish();
  return static_cast<int>(n);
}

}  // namespace mf::kin
