// Dataset files (kinematics/dataset/dataset.h), splits and category lists (splits.h), the .npz writer
// (npz.h): exact save/load round trip; truncated, corrupted (every sampled byte position),
// wrong-version and mismatched files fail naming the file; splits disjoint, eval held out,
// seeded ratio splits deterministic; windows against normalize_features(extract_windows) and
// bit-identical at 1 and 2 threads; skeleton datasets from BVH files (features and raw tracks);
// the .npz archive parsed here independently of the writer (zip central directory, local
// headers, inflate, CRC-32, .npy headers, array contents).
#include <doctest/doctest.h>
#include <unistd.h>
#include <xxhash.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "core/parallel.h"
#include "core/rng.h"
#include "core/binary_io.h"
#include "kinematics/formats/bvh.h"
#include "kinematics/dataset/dataset.h"
#include "kinematics/dataset/dataset_prepare.h"
#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/motion_jerk.h"
#include "kinematics/formats/npz.h"
#include "kinematics/dataset/resample.h"
#include "kinematics/character/rotation.h"
#include "kinematics/character/skeleton_character.h"
#include "kinematics/dataset/splits.h"
#include "kinematics/synth/synth.h"
#include "tests/support/temp_dir.h"
#include "tests/support/check.h"
#include "tests/support/shared_data.h"

using namespace mf;
using namespace mf::kin;
namespace fs = std::filesystem;

using mf::test::contains;

namespace {

// A fresh, empty folder per test; removed by the destructor.
std::string read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}
void write_bytes(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
}
void write_text(const std::string& path, const std::string& text) { write_bytes(path, text); }

template <class F>
std::string message_of(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "<no exception>";
}

// The DatasetError kind `f` throws (REQUIREs that it throws one).
template <class F>
DatasetError::Kind dataset_error_kind(F&& f, std::string* message = nullptr) {
  try {
    f();
  } catch (const DatasetError& e) {
    if (message) *message = e.what();
    return e.kind();
  }
  FAIL("expected a DatasetError");
  return DatasetError::Kind::Io;
}


const LoadedCharacter& human() {
  static const LoadedCharacter lc = load_character_by_name("human");
  return lc;
}

// Random features [T, D] and raw track [T, W] for a clip, from a seeded stream.
Tensor random_features(int T, int D, uint64_t seed) {
  Tensor t = Tensor::empty(Shape{T, D});
  Rng rng(seed);
  for (int64_t i = 0; i < t.numel(); ++i) t.data()[i] = static_cast<float>(rng.normal() * (1.0 + (i % D) * 0.01) + (i % 7));
  return t;
}
std::vector<double> random_raw(int T, int W, uint64_t seed) {
  std::vector<double> v(static_cast<size_t>(T) * W);
  Rng rng(seed);
  for (double& x : v) x = 100.0 * rng.normal();
  return v;
}

// A human dataset of `n` clips with random features (lengths 20..89 frames), alternating
// locomotion / upper-body, every third clip without a raw track, split 30 / 50 / 20 by seed 11.
Dataset make_dataset(int n = 12, std::vector<std::string> extra_names = {}) {
  DatasetBuilder b(human());
  const int D = make_feature_layout(*human().character).dim;
  const int W = raw_track_layout_of(*human().character).width();
  std::vector<ClipTag> tags;
  for (int i = 0; i < n; ++i) {
    const std::string name = i < static_cast<int>(extra_names.size()) ? extra_names[i] : "clip_" + std::to_string(i);
    const std::string cat = i % 2 ? "upper-body" : "locomotion";
    const int T = 20 + (i * 37) % 70;
    b.add_clip(name, cat, i % 4 == 3 ? 60.0 : 30.0, random_features(T, D, 100 + i),
               i % 3 == 2 ? std::vector<double>{} : random_raw(T, W, 500 + i));
    tags.push_back({name, cat});
  }
  b.set_split(split_by_ratio(tags, {0.3, 0.5, 0.2}, 11));
  b.set_provenance({{"test", "make_dataset"}});
  return b.finish();
}

void check_same_dataset(const Dataset& a, const Dataset& b) {
  CHECK(a.character() == b.character());
  CHECK(a.spec_hash() == b.spec_hash());
  CHECK(layout_to_json(a.layout()) == layout_to_json(b.layout()));
  CHECK(a.stats().mean == b.stats().mean);  // bit-exact through the JSON
  CHECK(a.stats().std == b.stats().std);
  CHECK(a.stats_from() == b.stats_from());
  CHECK(a.raw_layout().kind == b.raw_layout().kind);
  CHECK(a.raw_layout().columns == b.raw_layout().columns);
  CHECK(a.split().source == b.split().source);
  CHECK(a.split().target == b.split().target);
  CHECK(a.split().eval == b.split().eval);
  CHECK(a.split().method == b.split().method);
  CHECK(a.provenance() == b.provenance());
  REQUIRE(a.clips().size() == b.clips().size());
  for (size_t i = 0; i < a.clips().size(); ++i) {
    const DatasetClip &x = a.clips()[i], &y = b.clips()[i];
    INFO("clip " << x.name);
    CHECK(x.name == y.name);
    CHECK(x.category == y.category);
    CHECK(x.fps == y.fps);
    REQUIRE(x.features.shape() == y.features.shape());
    CHECK(std::memcmp(x.features.data(), y.features.data(), sizeof(float) * x.features.numel()) == 0);
    CHECK(x.raw == y.raw);
    CHECK(a.part_of(static_cast<int>(i)) == b.part_of(static_cast<int>(i)));
  }
}

}  // namespace

// --- file format ---

TEST_CASE("dataset: save/load round trip is exact") {
  test::ScopedTempDir dir("mf_test_dataset", "roundtrip");
  const Dataset d = make_dataset(12, {"walk_ünïcode", "a,b \"quoted\""});
  const std::string path = dir.file("human.mfds");
  d.save(path);
  const Dataset e = Dataset::load(path, character_spec_hash(human().spec));
  check_same_dataset(d, e);
  CHECK(e.source_path() == path);
  CHECK(e.find_clip("walk_ünïcode") == 0);
  CHECK(e.find_clip("nope") == -1);

  // Saving again over the file replaces it and leaves no temporary behind.
  const Dataset f = make_dataset(5);
  f.save(path);
  check_same_dataset(f, Dataset::load(path));
  int entries = 0;
  for (const auto& it : fs::directory_iterator(dir.path)) {
    (void)it;
    ++entries;
  }
  CHECK(entries == 1);
  // The same content gives the same bytes.
  const std::string path2 = dir.file("again.mfds");
  f.save(path2);
  CHECK(read_bytes(path) == read_bytes(path2));
}

TEST_CASE("dataset: a truncated file fails naming the file") {
  test::ScopedTempDir dir("mf_test_dataset", "truncated");
  const std::string path = dir.file("d.mfds");
  make_dataset(6).save(path);
  const std::string bytes = read_bytes(path);
  const std::string cut = dir.file("cut.mfds");
  for (size_t len : {size_t{0}, size_t{5}, size_t{31}, size_t{32}, size_t{100}, bytes.size() / 2, bytes.size() - 9,
                     bytes.size() - 1}) {
    INFO("length " << len << " of " << bytes.size());
    write_bytes(cut, bytes.substr(0, len));
    std::string msg;
    CHECK(dataset_error_kind([&] { Dataset::load(cut); }, &msg) == DatasetError::Kind::Truncated);
    CHECK(contains(msg, cut));
    CHECK(contains(msg, "truncated"));
  }
  // Trailing bytes are corruption, not truncation.
  write_bytes(cut, bytes + "x");
  std::string msg;
  CHECK(dataset_error_kind([&] { Dataset::load(cut); }, &msg) == DatasetError::Kind::Corrupt);
  CHECK(contains(msg, "trailing bytes"));
  // A missing file.
  CHECK(dataset_error_kind([&] { Dataset::load(dir.file("absent.mfds")); }, &msg) == DatasetError::Kind::Io);
  CHECK(contains(msg, "absent.mfds"));
}

TEST_CASE("dataset: one flipped byte anywhere fails to load") {
  test::ScopedTempDir dir("mf_test_dataset", "flipped");
  const std::string path = dir.file("d.mfds");
  make_dataset(6).save(path);
  const std::string bytes = read_bytes(path);
  const std::string bad = dir.file("bad.mfds");
  // The magic: not a dataset.
  {
    std::string b = bytes;
    b[2] ^= 0x01;
    write_bytes(bad, b);
    std::string msg;
    CHECK(dataset_error_kind([&] { Dataset::load(bad); }, &msg) == DatasetError::Kind::NotADataset);
    CHECK(contains(msg, bad));
  }
  // Header fields (version, length): the header checksum.
  for (size_t at : {size_t{9}, size_t{17}, size_t{26}}) {
    std::string b = bytes;
    b[at] ^= 0x10;
    write_bytes(bad, b);
    std::string msg;
    CHECK(dataset_error_kind([&] { Dataset::load(bad); }, &msg) == DatasetError::Kind::Corrupt);
    CHECK(contains(msg, "header checksum"));
  }
  // Every 97th byte of the body and the last bytes: the body checksum.
  std::vector<size_t> positions;
  for (size_t at = 32; at < bytes.size(); at += 97) positions.push_back(at);
  for (size_t k = 1; k <= 8; ++k) positions.push_back(bytes.size() - k);
  for (size_t at : positions) {
    INFO("byte " << at << " of " << bytes.size());
    std::string b = bytes;
    b[at] ^= 0x40;
    write_bytes(bad, b);
    std::string msg;
    CHECK(dataset_error_kind([&] { Dataset::load(bad); }, &msg) == DatasetError::Kind::Corrupt);
    CHECK(contains(msg, "checksum mismatch"));
    CHECK(contains(msg, bad));
  }
}

TEST_CASE("dataset: another format version is refused") {
  test::ScopedTempDir dir("mf_test_dataset", "version");
  const std::string path = dir.file("d.mfds");
  make_dataset(3).save(path);
  std::string b = read_bytes(path);
  const uint32_t v2 = 2;
  std::memcpy(&b[8], &v2, 4);
  const uint64_t h = XXH3_64bits(b.data(), 24);  // a well-formed header of version 2
  std::memcpy(&b[24], &h, 8);
  write_bytes(path, b);
  std::string msg;
  CHECK(dataset_error_kind([&] { Dataset::load(path); }, &msg) == DatasetError::Kind::UnsupportedVersion);
  CHECK(contains(msg, "format version 2"));
}

TEST_CASE("dataset: wrong character or spec hash is a mismatch") {
  test::ScopedTempDir dir("mf_test_dataset", "mismatch");
  const std::string path = dir.file("human.mfds");
  const Dataset d = make_dataset(4);
  d.save(path);
  const uint64_t h = character_spec_hash(human().spec);
  CHECK(d.spec_hash() == h);
  std::string msg;
  CHECK(dataset_error_kind([&] { Dataset::load(path, h ^ 1); }, &msg) == DatasetError::Kind::Mismatch);
  CHECK(contains(msg, path));
  CHECK(contains(msg, "'human'"));
  CHECK(contains(msg, io::hex64(h)));
  CHECK(contains(msg, io::hex64(h ^ 1)));

  const LoadedCharacter half = load_character_by_name("half-human");
  CHECK(character_spec_hash(half.spec) != h);
  CHECK(dataset_error_kind([&] { Dataset::load_for_character(path, half); }, &msg) == DatasetError::Kind::Mismatch);
  CHECK(contains(msg, "half-human"));
  CHECK_NOTHROW(Dataset::load_for_character(path, human()));

  // The hash is of the canonical JSON: key order and spacing do not matter, values do.
  const nlohmann::json doc = human().spec.document;
  const CharacterSpec again = parse_character_spec(nlohmann::json::parse(doc.dump(4)), fs::path(MF_SOURCE_DIR) / "assets/characters");
  CHECK(character_spec_hash(again) == h);
  nlohmann::json changed = doc;
  changed["name"] = "human2";
  CHECK(character_spec_hash(parse_character_spec(changed, fs::path(MF_SOURCE_DIR) / "assets/characters")) != h);

  // Not a dataset at all.
  const std::string bvh = (fs::path(MF_SOURCE_DIR) / "assets/skeletons/human.bvh").string();
  CHECK(dataset_error_kind([&] { Dataset::load(bvh); }, &msg) == DatasetError::Kind::NotADataset);
  CHECK_FALSE(looks_like_dataset_file(bvh));
  CHECK(looks_like_dataset_file(path));
  CHECK_FALSE(looks_like_dataset_file(dir.file("absent")));
}

TEST_CASE("dataset: saving into a missing folder names the file") {
  const Dataset d = make_dataset(2);
  const std::string path = "/nonexistent_mf_dir/sub/d.mfds";
  std::string msg;
  CHECK(dataset_error_kind([&] { d.save(path); }, &msg) == DatasetError::Kind::Io);
  CHECK(contains(msg, path));
}

// --- builder ---

TEST_CASE("dataset: builder rejects bad clips and splits") {
  DatasetBuilder b(human());
  const int D = make_feature_layout(*human().character).dim;
  const int W = raw_track_layout_of(*human().character).width();
  CHECK(W > 0);
  b.add_clip("a", "locomotion", 30, random_features(10, D, 1));
  CHECK(contains(message_of([&] { b.add_clip("a", "x", 30, random_features(10, D, 1)); }), "added twice"));
  CHECK(contains(message_of([&] { b.add_clip("", "x", 30, random_features(10, D, 1)); }), "empty clip name"));
  CHECK(contains(message_of([&] { b.add_clip("b", "x", 0, random_features(10, D, 1)); }), "fps"));
  const std::string shape_msg = message_of([&] { b.add_clip("b", "x", 30, random_features(10, D + 1, 1)); });
  CHECK(contains(shape_msg, "clip 'b'"));
  CHECK(contains(shape_msg, std::to_string(D + 1)));
  Tensor nan = random_features(10, D, 2);
  nan.data()[3 * D + 5] = std::nanf("");
  const std::string nan_msg = message_of([&] { b.add_clip("b", "x", 30, nan); });
  CHECK(contains(nan_msg, "frame 3 channel 5"));
  CHECK(contains(message_of([&] { b.add_clip("b", "x", 30, random_features(10, D, 1), random_raw(9, W, 1)); }),
                 "raw track has"));
  // The builder copies the features: editing the caller's tensor later changes nothing.
  Tensor f = random_features(10, D, 3);
  b.add_clip("c", "upper-body", 30, f, random_raw(10, W, 3));
  const float before = f.data()[0];
  f.data()[0] = 1234.5f;
  DatasetSplit overlap;
  overlap.source = {"a"};
  overlap.eval = {"a"};
  const std::string split_msg = message_of([&] { b.set_split(overlap); });
  CHECK(contains(split_msg, "'a'"));
  CHECK(contains(split_msg, "source"));
  CHECK(contains(split_msg, "eval"));
  DatasetSplit all_eval;
  all_eval.eval = {"a", "c"};
  b.set_split(all_eval);
  CHECK(contains(message_of([&] { b.finish(); }), "no clips in split part 'train'"));
  b.set_split({});
  const Dataset d = b.finish();
  CHECK(d.clips()[1].features.data()[0] == before);
  CHECK(d.clips().size() == 2);
  CHECK(b.num_clips() == 0);  // left empty, reusable
}

TEST_CASE("dataset: stats are computed on the chosen training clips only") {
  DatasetBuilder b(human());
  const int D = make_feature_layout(*human().character).dim;
  Tensor ones = Tensor::full(Shape{4, D}, 1.0f), big = Tensor::full(Shape{4, D}, 100.0f);
  for (int64_t i = 0; i < ones.numel(); ++i) ones.data()[i] += (i / D) % 2 ? 0.5f : -0.5f;  // std 0.5
  b.add_clip("train", "locomotion", 30, ones);
  b.add_clip("held_out", "locomotion", 30, big);
  DatasetSplit s;
  s.source = {"train"};
  s.eval = {"held_out"};
  b.set_split(s);
  const Dataset d = b.finish(SplitPart::Train);
  for (int k = 0; k < D; ++k) {
    CHECK(d.stats().mean[k] == doctest::Approx(1.0));
    CHECK(d.stats().std[k] == doctest::Approx(0.5));
  }
  CHECK(d.stats_from() == SplitPart::Train);
}

// --- splits ---

namespace {
std::vector<ClipTag> many_clips(int n) {
  std::vector<ClipTag> v;
  for (int i = 0; i < n; ++i) v.push_back({"c" + std::to_string(1000 + i * 7919 % 1000), i % 3 ? "locomotion" : "upper-body"});
  return v;
}
void check_partition(const DatasetSplit& s, const std::vector<ClipTag>& clips) {
  std::set<std::string> all;
  for (const auto& c : clips) all.insert(c.name);
  std::set<std::string> seen;
  for (const auto* list : {&s.source, &s.target, &s.eval})
    for (const auto& n : *list) {
      CHECK(all.count(n) == 1);
      CHECK(seen.insert(n).second);  // in exactly one list
    }
  CHECK(seen == all);
  CHECK_NOTHROW(validate_split(s, "test"));
}
}  // namespace

TEST_CASE("splits: a ratio split is disjoint, covers every clip and holds eval out") {
  const std::vector<ClipTag> clips = many_clips(200);
  const DatasetSplit s = split_by_ratio(clips, {0.25, 0.6, 0.15}, 5);
  check_partition(s, clips);
  // Per category: n_eval = round(n * 0.15), n_source = round(n * 0.25), the rest target.
  std::map<std::string, int> n_cat, n_src, n_eval;
  std::map<std::string, std::string> cat_of;
  for (const auto& c : clips) ++n_cat[c.category], cat_of[c.name] = c.category;
  for (const auto& n : s.source) ++n_src[cat_of[n]];
  for (const auto& n : s.eval) ++n_eval[cat_of[n]];
  for (const auto& [cat, n] : n_cat) {
    CHECK(n_eval[cat] == std::llround(0.15 * n));
    CHECK(n_src[cat] == std::llround(0.25 * n));
  }
  CHECK(s.method["kind"] == "ratio");
  CHECK(s.method["seed"] == 5);

  // In a dataset: windows of a part come only from that part's clips; train excludes eval.
  const Dataset d = make_dataset(30);
  std::set<int> eval_clips;
  for (int c : d.clip_indices(SplitPart::Eval)) eval_clips.insert(c);
  CHECK(!eval_clips.empty());
  CHECK(!d.clip_indices(SplitPart::Source).empty());
  CHECK(!d.clip_indices(SplitPart::Target).empty());
  for (const WindowRef& r : d.windows(SplitPart::Source, 8, 4).refs) CHECK(d.part_of(r.clip) == SplitPart::Source);
  for (const WindowRef& r : d.windows(SplitPart::Train, 8, 4).refs) CHECK(eval_clips.count(r.clip) == 0);
  for (const WindowRef& r : d.windows(SplitPart::Eval, 8, 4).refs) CHECK(eval_clips.count(r.clip) == 1);
  CHECK(d.clip_indices(SplitPart::Unassigned).empty());
}

TEST_CASE("splits: a seeded ratio split is deterministic") {
  const std::vector<ClipTag> clips = many_clips(120);
  const DatasetSplit a = split_by_ratio(clips, {0.3, 0.5, 0.2}, 42);
  const DatasetSplit b = split_by_ratio(clips, {0.3, 0.5, 0.2}, 42);
  CHECK(a.source == b.source);
  CHECK(a.target == b.target);
  CHECK(a.eval == b.eval);
  // The input order does not matter.
  std::vector<ClipTag> reversed(clips.rbegin(), clips.rend());
  const DatasetSplit r = split_by_ratio(reversed, {0.3, 0.5, 0.2}, 42);
  CHECK(a.source == r.source);
  CHECK(a.eval == r.eval);
  // Another seed gives another split (of the same sizes).
  const DatasetSplit c = split_by_ratio(clips, {0.3, 0.5, 0.2}, 43);
  CHECK(c.source.size() == a.source.size());
  CHECK(c.source != a.source);
  // Without stratification the counts follow the whole set.
  const DatasetSplit u = split_by_ratio(clips, {1, 1, 2}, 1, false);
  check_partition(u, clips);
  CHECK(u.eval.size() == 60);
  CHECK(u.source.size() == 30);
  // Bad ratios and duplicate names.
  CHECK_THROWS_AS(split_by_ratio(clips, {0, 0, 0}, 1), std::invalid_argument);
  CHECK_THROWS_AS(split_by_ratio(clips, {-1, 1, 1}, 1), std::invalid_argument);
  std::vector<ClipTag> dup = clips;
  dup.push_back(clips[3]);
  CHECK(contains(message_of([&] { split_by_ratio(dup, {1, 1, 1}, 1); }), "appears twice"));
}

TEST_CASE("splits: name lists, the --split option and list files") {
  test::ScopedTempDir dir("mf_test_dataset", "lists");
  const std::vector<std::string> names = {"a", "b", "c", "d", "e", "f"};
  SplitLists l;
  l.source = std::vector<std::string>{"a", "b"};
  l.eval = std::vector<std::string>{"f"};
  DatasetSplit s = split_by_lists(names, l);  // target: the rest
  CHECK(s.source == std::vector<std::string>{"a", "b"});
  CHECK(s.target == std::vector<std::string>{"c", "d", "e"});
  CHECK(s.eval == std::vector<std::string>{"f"});
  // Overlaps and unknown names fail naming the clip and the lists.
  l.target = std::vector<std::string>{"c", "f"};
  const std::string overlap = message_of([&] { split_by_lists(names, l); });
  CHECK(contains(overlap, "'f'"));
  CHECK(contains(overlap, "target"));
  CHECK(contains(overlap, "eval"));
  l.target = std::vector<std::string>{"c", "zz"};
  CHECK(contains(message_of([&] { split_by_lists(names, l); }), "'zz'"));

  // List files: comments, blank lines, paths as stems; duplicates refused.
  write_text(dir.file("src.txt"), "# source clips\na\n\nmocap/x/b.bvh\r\n  c  \n");
  CHECK(read_name_list(dir.file("src.txt")) == std::vector<std::string>{"a", "b", "c"});
  write_text(dir.file("dup.txt"), "a\nb\na\n");
  CHECK(contains(message_of([&] { read_name_list(dir.file("dup.txt")); }), "dup.txt:3"));
  write_text(dir.file("eval.txt"), "e\n");

  SplitRequest r = parse_split_option("source=" + dir.file("src.txt") + ",eval=" + dir.file("eval.txt"));
  CHECK(r.kind == SplitRequest::Kind::Lists);
  std::vector<ClipTag> tags;
  for (const auto& n : names) tags.push_back({n, ""});
  s = make_split(r, tags);
  CHECK(s.source == std::vector<std::string>{"a", "b", "c"});
  CHECK(s.target == std::vector<std::string>{"d", "f"});
  CHECK(s.eval == std::vector<std::string>{"e"});
  CHECK(s.method["kind"] == "lists");

  r = parse_split_option("ratio=0.2:0.7:0.1,seed=9,stratify=0");
  CHECK(r.kind == SplitRequest::Kind::Ratio);
  CHECK(r.ratios.source == 0.2);
  CHECK(r.ratios.target == 0.7);
  CHECK(r.ratios.eval == 0.1);
  CHECK(r.seed == 9);
  CHECK_FALSE(r.stratify);
  for (const char* bad : {"", "ratio=1:2", "ratio=1:2:x", "ratio=0:0:0", "seed=3", "ratio=1:1:1,source=a.txt",
                          "source=a.txt,seed=2", "eval=e.txt", "bogus=1", "ratio", "ratio=1:1:1,ratio=1:1:1"}) {
    INFO(bad);
    CHECK_THROWS_AS(parse_split_option(bad), std::invalid_argument);
  }
  CHECK(contains(message_of([] { parse_split_option("bogus=1"); }), "unknown key 'bogus'"));
}

TEST_CASE("categories: CSV lists with a name or a file column, aliases") {
  test::ScopedTempDir dir("mf_test_dataset", "categories");
  write_text(dir.file("index.csv"),
             "file,source,category,frames\n"
             "mocap/a/locomotion/walk_001.bvh,x,locomotion,10\n"
             "\"mocap/a/actions/wave,left.bvh\",x,actions,12\r\n"
             "\n"
             "mocap/a/actions/bow_001.bvh,x,actions,9\n");
  const CategoryTable t = read_category_csv(dir.file("index.csv"), {{"actions", "upper-body"}});
  CHECK(t.size() == 3);
  CHECK(t.at("walk_001") == "locomotion");
  CHECK(t.at("wave,left") == "upper-body");
  CHECK(t.at("bow_001") == "upper-body");

  write_text(dir.file("clips.csv"), "name,category\nw1,locomotion\ng1,upper-body\n");
  CHECK(read_category_csv(dir.file("clips.csv")).at("g1") == "upper-body");
  write_text(dir.file("nocat.csv"), "name,kind\nw1,locomotion\n");
  CHECK(contains(message_of([&] { read_category_csv(dir.file("nocat.csv")); }), "no 'category' column"));
  write_text(dir.file("conflict.csv"), "name,category\nw1,locomotion\nw1,upper-body\n");
  CHECK(contains(message_of([&] { read_category_csv(dir.file("conflict.csv")); }), "conflict.csv:3"));
  write_text(dir.file("short.csv"), "name,x,category\nw1,locomotion\n");
  CHECK(contains(message_of([&] { read_category_csv(dir.file("short.csv")); }), "short.csv:2"));

  const std::string index = std::string(MF_SHARED_DATA_DIR) + "/mocap/INDEX.csv";
  if (!fs::exists(index)) {
    MESSAGE("skipped the INDEX.csv part: " << index << " is absent (the shared data folder is not checked out)");
    return;
  }
  const CategoryTable real = read_category_csv(index, {{"actions", "upper-body"}});
  CHECK(real.size() > 400);
  std::set<std::string> tags;
  for (const auto& [n, c] : real) tags.insert(c);
  CHECK(tags.count("locomotion") == 1);
  CHECK(tags.count("upper-body") == 1);
}

// --- windows ---

TEST_CASE("dataset: windows are channel-first, normalised, and match extract_windows") {
  const Dataset d = make_dataset(10);
  const int D = d.layout().dim;
  for (int window : {1, 16, 32}) {
    for (int stride : {1, 5}) {
      for (const std::string& cat : {std::string(), std::string("upper-body")}) {
        INFO("window " << window << " stride " << stride << " category '" << cat << "'");
        const DatasetWindows w = d.windows(SplitPart::All, window, stride, cat);
        // Expected: every clip's windows in clip order, [n, window, D] normalised, transposed.
        size_t n = 0;
        for (int c : d.clip_indices(SplitPart::All, cat)) {
          const DatasetClip& clip = d.clips()[c];
          if (!cat.empty()) CHECK(clip.category == cat);
          const std::vector<int> starts = window_starts(clip.num_frames(), window, stride);
          const Tensor expect = normalize_features(extract_windows(clip.features, window, stride), d.stats());  // [n, W, D]
          for (size_t k = 0; k < starts.size(); ++k, ++n) {
            REQUIRE(n < w.refs.size());
            CHECK(w.refs[n].clip == c);
            CHECK(w.refs[n].start == starts[k]);
            bool same = true;
            for (int dd = 0; dd < D && same; ++dd)
              for (int t = 0; t < window && same; ++t)
                same = w.data.data()[(n * D + dd) * window + t] == expect.data()[(k * window + t) * D + dd];
            CHECK(same);
          }
        }
        CHECK(w.refs.size() == n);
        CHECK(w.data.shape() == Shape{static_cast<int64_t>(n), D, window});
      }
    }
  }
  // A window longer than every clip: none, shape [0, D, window].
  const DatasetWindows none = d.windows(SplitPart::All, 1000);
  CHECK(none.refs.empty());
  CHECK(none.data.shape() == Shape{0, D, 1000});
  CHECK_THROWS_AS(d.windows(SplitPart::All, 0), std::invalid_argument);
  CHECK_THROWS_AS(d.windows(SplitPart::All, 8, 0), std::invalid_argument);
}

TEST_CASE("dataset: windows are bit-identical with 1 and 2 threads") {
  const Dataset d = make_dataset(12);
  const int saved = num_threads();
  set_num_threads(1);
  const DatasetWindows a = d.windows(SplitPart::Train, 32, 1);
  set_num_threads(2);
  const DatasetWindows b = d.windows(SplitPart::Train, 32, 1);
  set_num_threads(saved);
  REQUIRE(a.data.shape() == b.data.shape());
  CHECK(a.data.numel() * 1 >= (int64_t{1} << 15));  // large enough to run in parallel
  CHECK(std::memcmp(a.data.data(), b.data.data(), sizeof(float) * a.data.numel()) == 0);
}

// --- skeleton datasets from BVH ---

namespace {
// A motion on the human: root walking along x with a turn, bobbing, every joint swinging.
Motion swinging_motion(const Character& c, int frames, double fps, double phase) {
  Motion m;
  m.fps = fps;
  const Pose rest = c.rest_pose();
  for (int t = 0; t < frames; ++t) {
    const double time = t / fps;
    Pose p = rest;
    p.root_position = rest.root_position + Eigen::Vector3d(1.2 * time, 0.2 * std::sin(time), 0.03 * std::sin(7 * time));
    p.root_rotation = yaw_rotation(0.4 * time + phase) * c.root_reference().conjugate();
    for (size_t j = 0; j < c.joints().size(); ++j) {
      const Eigen::Vector3d axis = Eigen::Vector3d(std::sin(1.0 + j), std::cos(2.0 * j), 0.5).normalized();
      const Eigen::Quaterniond q(Eigen::AngleAxisd(0.5 * std::sin(3.0 * time + 0.7 * j + phase), axis));
      const int o = c.joints()[j].value_offset;
      p.joint_values[o] = q.w(), p.joint_values[o + 1] = q.x(), p.joint_values[o + 2] = q.y(), p.joint_values[o + 3] = q.z();
    }
    m.frames.push_back(p);
  }
  return m;
}
}  // namespace

TEST_CASE("dataset: build_skeleton_dataset encodes BVH clips and keeps their raw tracks") {
  test::ScopedTempDir dir("mf_test_dataset", "skeleton");
  const LoadedCharacter& lc = human();
  const auto& sc = dynamic_cast<const SkeletonCharacter&>(*lc.character);  // checks the raw layout against skeleton()
  std::vector<std::string> files;
  for (int i = 0; i < 5; ++i) {
    const std::string f = dir.file((i % 2 ? "wave_" : "walk_") + std::to_string(i) + ".bvh");
    sc.write_motion_file(swinging_motion(sc, 50 + 10 * i, i == 2 ? 60.0 : 30.0, 0.3 * i), f);
    files.push_back(f);
  }
  write_text(dir.file("cats.csv"), "file,category\nwalk_0.bvh,locomotion\nwave_1.bvh,upper-body\nwalk_2.bvh,locomotion\n"
                                   "wave_3.bvh,upper-body\nwalk_4.bvh,locomotion\n");
  write_text(dir.file("files.txt"), "# clips\nwalk_0.bvh\nwave_1.bvh\nwalk_2.bvh\nwave_3.bvh\nwalk_4.bvh\n");
  std::vector<std::string> sorted_files = files;  // a folder is listed in sorted order
  std::sort(sorted_files.begin(), sorted_files.end());
  CHECK(collect_motion_files(dir.path.string()) == sorted_files);
  CHECK(collect_motion_files(dir.file("files.txt")) == files);
  CHECK(collect_motion_files(files[1]) == std::vector<std::string>{files[1]});
  CHECK_THROWS_AS(collect_motion_files(dir.file("absent")), std::runtime_error);

  SkeletonDatasetOptions opt;
  opt.categories = read_category_csv(dir.file("cats.csv"));
  opt.split = parse_split_option("ratio=0.4:0.4:0.2,seed=3");
  std::vector<std::string> progress;
  opt.progress = [&](int done, int total, const std::string& clip) {
    CHECK(total == 5);
    CHECK(done == static_cast<int>(progress.size()) + 1);
    progress.push_back(clip);
  };
  const int saved = num_threads();
  set_num_threads(2);
  const Dataset d = build_skeleton_dataset(lc, files, opt);
  set_num_threads(1);
  opt.progress = nullptr;
  const Dataset d1 = build_skeleton_dataset(lc, files, opt);
  set_num_threads(saved);
  check_same_dataset(d, d1);  // thread count does not matter
  CHECK(progress == std::vector<std::string>{"walk_0", "wave_1", "walk_2", "wave_3", "walk_4"});
  CHECK(d.character() == "human");
  CHECK(d.raw_layout().kind == RawTrackKind::BvhChannels);
  CHECK(d.raw_layout().width() == sc.skeleton().num_channels);
  CHECK(d.raw_layout().columns[0] == sc.skeleton().joints[0].name + "." + bvh_channel_name(sc.skeleton().joints[0].channels[0]));
  CHECK(d.split().source.size() + d.split().target.size() + d.split().eval.size() == 5);

  for (size_t i = 0; i < files.size(); ++i) {
    const DatasetClip& c = d.clips()[i];
    INFO(c.name);
    CHECK(c.category == (i % 2 ? "upper-body" : "locomotion"));
    CHECK(c.fps == 30.0);
    Motion m = sc.motion_from_bvh(read_bvh(files[i]));
    if (std::fabs(m.fps - 30.0) > 30e-6) m = resample_motion(sc, m, 30.0);
    m.fps = 30.0;
    const Tensor f = encode_motion(sc, m, lc.contact);
    CHECK(f.shape() == c.features.shape());
    CHECK_ALLCLOSE(c.features, f, 0.0, 0.0);
    // The raw track gives the motion back (body positions within 1e-9 m).
    const Motion back = motion_from_raw_track(sc, d, static_cast<int>(i));
    REQUIRE(back.frames.size() == m.frames.size());
    double worst = 0;
    BodyFrames fa, fb;
    for (size_t t = 0; t < m.frames.size(); ++t) {
      sc.forward_kinematics(m.frames[t], fa);
      sc.forward_kinematics(back.frames[t], fb);
      for (size_t b = 0; b < fa.position.size(); ++b) worst = std::max(worst, (fa.position[b] - fb.position[b]).norm());
    }
    CHECK(worst < 1e-9);
  }
  CHECK(d.clips()[2].num_frames() == 35);  // 70 frames at 60 fps resampled to 30

  // Unknown category with require_category, duplicate stems, an MJCF character.
  opt.require_category = true;
  opt.categories.erase("wave_3");
  CHECK(contains(message_of([&] { build_skeleton_dataset(lc, files, opt); }), "'wave_3'"));
  fs::create_directories(dir.path / "sub");
  fs::copy_file(files[0], dir.path / "sub" / "walk_0.bvh");
  std::vector<std::string> dup = files;
  dup.push_back((dir.path / "sub" / "walk_0.bvh").string());
  CHECK(contains(message_of([&] { build_skeleton_dataset(lc, dup, {}); }), "must be unique"));
  const LoadedCharacter robot = load_character_by_name("small-humanoid");
  CHECK(contains(message_of([&] { build_skeleton_dataset(robot, files, {}); }), "not a BVH skeleton"));
  CHECK(raw_track_layout_of(*robot.character).kind == RawTrackKind::Qpos);
}

TEST_CASE("dataset: a human dataset from real Bandai clips (shared data)") {
  const fs::path root = MF_SHARED_DATA_DIR;
  const fs::path index = root / "mocap/INDEX.csv";
  if (!fs::exists(index)) {
    MESSAGE("skipped: " << index.string() << " is absent (the shared data folder ../shared/data is not checked out)");
    return;
  }
  const LoadedCharacter lc = load_character_by_name("bandai-human", SpecSearchPaths{{root}});
  std::vector<std::string> files;
  for (const char* f : {"locomotion/dataset-1_walk_normal_001.bvh", "actions/dataset-1_bow_active_001.bvh",
                        "actions/dataset-1_bow_normal_001.bvh", "locomotion/dataset-1_run_normal_001.bvh"}) {
    const fs::path p = root / "mocap/bandai_namco" / f;
    if (fs::exists(p)) files.push_back(p.string());
  }
  REQUIRE(files.size() >= 2);
  SkeletonDatasetOptions opt;
  opt.categories = read_category_csv(index.string(), {{"actions", "upper-body"}});
  opt.require_category = true;
  opt.split = parse_split_option("ratio=0.5:0.5:0,seed=1");
  const Dataset d = build_skeleton_dataset(lc, files, opt);
  test::ScopedTempDir dir("mf_test_dataset", "bandai");
  d.save(dir.file("bandai.mfds"));
  const Dataset e = Dataset::load_for_character(dir.file("bandai.mfds"), lc);
  check_same_dataset(d, e);
  std::set<std::string> cats;
  for (const auto& c : e.clips()) cats.insert(c.category);
  CHECK(cats.count("locomotion") == 1);
  CHECK(cats.count("upper-body") == 1);
  const DatasetWindows w = e.windows(SplitPart::All, 32, 16);
  CHECK(w.data.size(1) == e.layout().dim);
  // Normalised features of the training clips: mean ~0, std ~1 (or kept units for constant channels).
  const DatasetWindows all = e.windows(SplitPart::Train, 1, 1);
  const int64_t N = all.data.size(0), D = all.data.size(1);
  double worst_mean = 0;
  for (int64_t k = 0; k < D; ++k) {
    double s = 0;
    for (int64_t n = 0; n < N; ++n) s += all.data.data()[n * D + k];
    worst_mean = std::max(worst_mean, std::fabs(s / N));
  }
  CHECK(worst_mean < 1e-4);
}

// --- summary ---

TEST_CASE("dataset: the summary names the character, the categories and the split") {
  test::ScopedTempDir dir("mf_test_dataset", "summary");
  const std::string path = dir.file("d.mfds");
  const Dataset d = make_dataset(8);
  d.save(path);
  const std::string out_path = dir.file("summary.txt");
  std::FILE* f = std::fopen(out_path.c_str(), "w");
  REQUIRE(f);
  print_dataset_summary(path, f, true);
  std::fclose(f);
  const std::string s = read_bytes(out_path);
  CHECK(contains(s, "character: human"));
  CHECK(contains(s, io::hex64(d.spec_hash())));
  CHECK(contains(s, "clips: 8"));
  CHECK(contains(s, "source / locomotion"));
  CHECK(contains(s, "eval / upper-body"));
  CHECK(contains(s, "raw track: bvh-channels"));
  CHECK(contains(s, d.layout().names.back()));  // --all lists every channel
  std::FILE* g = std::fopen(out_path.c_str(), "w");
  REQUIRE(g);
  CHECK_THROWS_AS(print_dataset_summary(dir.file("absent.mfds"), g), DatasetError);
  std::fclose(g);
}

TEST_CASE("dataset: describe_dataset_file gives the summary as text and fails like load") {
  test::ScopedTempDir dir("mf_test_dataset", "describe");
  const Dataset d = make_dataset(6);
  d.save(dir.file("d.mfds"));
  const std::string s = describe_dataset_file(dir.file("d.mfds"));
  CHECK(contains(s, "character: human"));
  CHECK(contains(s, "clips: 6"));
  CHECK(contains(s, dir.file("d.mfds")));
  CHECK_FALSE(contains(s, d.layout().names.back()));  // channel names only with `all`
  CHECK(contains(describe_dataset_file(dir.file("d.mfds"), true), d.layout().names.back()));
  std::string bytes = read_bytes(dir.file("d.mfds"));
  write_bytes(dir.file("cut.mfds"), bytes.substr(0, bytes.size() / 2));
  std::string msg;
  CHECK(dataset_error_kind([&] { describe_dataset_file(dir.file("cut.mfds")); }, &msg) == DatasetError::Kind::Truncated);
  CHECK(contains(msg, "cut.mfds"));
}

// --- prepare_dataset (moreflow prepare) ---

namespace {

// Synthesised human clips written as BVH files with their clips.csv; returns the files.
std::vector<std::string> write_synth_folder(const mf::test::ScopedTempDir& dir, int count, const char* kinds) {
  const auto& hs = dynamic_cast<const SkeletonCharacter&>(*human().character);
  const auto clips = synthesize_clips(hs, count, 5, parse_synth_kinds(kinds), 2.0);
  write_synth_clips(hs, clips, dir.path);
  return collect_motion_files(dir.path.string());
}

}  // namespace

TEST_CASE("prepare: routes, kept split parts, categories and IK reports") {
  test::ScopedTempDir dir("mf_test_dataset", "prepare");
  const std::vector<std::string> files = write_synth_folder(dir, 8, "walk,wave-left,run,clap");
  const CategoryTable tags = read_category_csv(dir.file("clips.csv"));
  const LoadedCharacter half = load_character_by_name("half-human");
  const LoadedCharacter robot = load_character_by_name("small-humanoid");
  CHECK(choose_prepare_route(human(), human()) == PrepareRoute::Same);
  CHECK(choose_prepare_route(human(), load_character_by_name("human")) == PrepareRoute::Same);
  CHECK(choose_prepare_route(human(), half) == PrepareRoute::Skeleton);
  CHECK(choose_prepare_route(human(), robot) == PrepareRoute::Ik);
  CHECK_THROWS_WITH_AS(choose_prepare_route(robot, human()), doctest::Contains("not a BVH skeleton"), std::invalid_argument);

  PrepareOptions opt;
  opt.categories = tags;
  opt.require_category = true;
  opt.split = parse_split_option("ratio=0.25:0.5:0.25,seed=2");
  // Human source domain: source + eval clips, encoded as read (same as build_skeleton_dataset).
  opt.keep = parse_split_parts("source,eval");
  PrepareReport hr;
  const Dataset hd = prepare_dataset(human(), human(), files, opt, &hr);
  CHECK(hr.route == PrepareRoute::Same);
  CHECK(hd.clip_indices(SplitPart::Target).empty());
  CHECK(hd.clips().size() == hd.split().source.size() + hd.split().eval.size());
  CHECK(hr.skipped_clips == static_cast<int>(hd.split().target.size()));
  SkeletonDatasetOptions so;
  so.categories = tags;
  const Dataset ref = build_skeleton_dataset(human(), files, so);
  for (const DatasetClip& c : hd.clips()) {
    const int k = ref.find_clip(c.name);
    REQUIRE(k >= 0);
    CHECK(c.category == ref.clips()[k].category);
    CHECK(c.category == tags.at(c.name));
    CHECK(std::memcmp(c.features.data(), ref.clips()[k].features.data(), c.features.numel() * sizeof(float)) == 0);
  }
  // Target domains: target clips only, the same split recorded whole.
  opt.keep = parse_split_parts("target");
  PrepareReport rr;
  const Dataset rd = prepare_dataset(human(), robot, files, opt, &rr);
  CHECK(rr.route == PrepareRoute::Ik);
  CHECK(rd.character() == "small-humanoid");
  CHECK(rd.split().source == hd.split().source);
  CHECK(rd.split().eval == hd.split().eval);
  CHECK(rd.clips().size() == hd.split().target.size());
  for (const DatasetClip& c : rd.clips()) {
    CHECK(rd.part_of(rd.find_clip(c.name)) == SplitPart::Target);
    CHECK(hd.find_clip(c.name) < 0);  // disjoint from the human source domain
  }
  CHECK(rd.raw_layout().kind == RawTrackKind::Qpos);
  CHECK(rr.ee_error_mean > 0);
  CHECK(rr.ee_error_p95 >= rr.ee_error_mean);
  CHECK(rr.ee_error_p95 < 0.1);
  CHECK(rr.limit_violations == 0);
  CHECK(rr.joint_frames > 0);
  CHECK(rr.ik_frames_per_second() > 0);
  REQUIRE(rr.clips.size() == rd.clips().size());
  for (size_t i = 0; i < rr.clips.size(); ++i) {
    CHECK(rr.clips[i].name == rd.clips()[i].name);
    CHECK(rr.clips[i].ik.frames == rd.clips()[i].num_frames());
  }
  // The stored qpos track decodes to the motion whose features were stored.
  const Character& mc = *robot.character;
  const Motion back = motion_from_raw_track(mc, rd, 0);
  // The jerk report is the IK result's own: frames with the stencil, the count over the
  // threshold and each clip's p99 agree with kinematics/character/motion_jerk.h on the stored motions.
  {
    int64_t stencil_frames = 0, over = 0;
    std::vector<double> all;
    for (size_t i = 0; i < rd.clips().size(); ++i) {
      const Motion mi = motion_from_raw_track(mc, rd, static_cast<int>(i));
      const std::vector<double> j = largest_body_jerk(body_positions(mc, mi), int(mi.frames.size()), mc.num_bodies(), mi.fps);
      int clip_over = 0;
      for (double v : j)
        if (std::isfinite(v)) ++stencil_frames, clip_over += v > opt.jerk_threshold;
      over += clip_over;
      CHECK(rr.clips[i].jerk_frames_over == clip_over);
      CHECK(rr.clips[i].jerk_p99 == doctest::Approx(percentile(j, 99)).epsilon(1e-6));
      all.insert(all.end(), j.begin(), j.end());
    }
    CHECK(rr.jerk_frames == stencil_frames);
    CHECK(rr.jerk_frames_over == over);
    CHECK(rr.jerk_p99 == doctest::Approx(percentile(all, 99)).epsilon(1e-6));
    CHECK(rr.jerk_p50 > 0);
    CHECK(rr.jerk_p99 >= rr.jerk_p50);
  }
  const Tensor again = encode_motion(mc, back, robot.contact);
  CHECK(std::memcmp(again.data(), rd.clips()[0].features.data(), again.numel() * sizeof(float)) == 0);
  // Half-human by scaling: root height channel is half the human's for the same clip.
  opt.keep = {};
  const Dataset half_d = prepare_dataset(human(), half, files, opt);
  const Dataset hum_all = prepare_dataset(human(), human(), files, opt);
  const int z = half_d.layout().root_height_offset;
  for (size_t i = 0; i < half_d.clips().size(); ++i) {
    const Tensor& a = half_d.clips()[i].features;
    const Tensor& b = hum_all.clips()[i].features;
    double worst = 0;
    for (int64_t t = 0; t < a.size(0); ++t)
      worst = std::max(worst, std::fabs(a.data()[t * a.size(1) + z] - 0.5 * b.data()[t * b.size(1) + z]));
    CHECK(worst < 1e-4);
  }
}

TEST_CASE("prepare: the result is bit-identical with 1 and 2 threads") {
  test::ScopedTempDir dir("mf_test_dataset", "prepare_threads");
  const std::vector<std::string> files = write_synth_folder(dir, 5, "walk,punch");
  const LoadedCharacter robot = load_character_by_name("quadruped-arm");
  PrepareOptions opt;
  opt.categories = read_category_csv(dir.file("clips.csv"));
  opt.threads = 1;
  const Dataset a = prepare_dataset(human(), robot, files, opt);
  opt.threads = 2;
  std::vector<std::string> order;
  opt.progress = [&](int done, int total, const PrepareClipReport& c) {
    CHECK(total == 5);
    CHECK(done == static_cast<int>(order.size()) + 1);
    order.push_back(c.name);
  };
  const Dataset b = prepare_dataset(human(), robot, files, opt);
  check_same_dataset(a, b);
  REQUIRE(order.size() == a.clips().size());
  for (size_t i = 0; i < order.size(); ++i) CHECK(order[i] == a.clips()[i].name);
}

TEST_CASE("prepare: speeds add faster copies of each clip, in their original's split part") {
  test::ScopedTempDir dir("mf_test_dataset", "prepare_speeds");
  const std::vector<std::string> files = write_synth_folder(dir, 4, "walk,run");
  PrepareOptions opt;
  opt.categories = read_category_csv(dir.file("clips.csv"));
  opt.split = parse_split_option("ratio=0.25:0.5:0.25,seed=2");
  const Dataset plain = prepare_dataset(human(), human(), files, opt);
  REQUIRE_FALSE(plain.clip_indices(SplitPart::Eval).empty());  // the eval check below is not 0 == 0
  CHECK_FALSE(plain.provenance().contains("speeds"));  // default datasets are what they were
  opt.speeds = {1.0, 2.0};
  PrepareReport rep;
  const Dataset fast = prepare_dataset(human(), human(), files, opt, &rep);
  REQUIRE(fast.clips().size() == 2 * plain.clips().size());
  CHECK(fast.provenance().at("speeds") == nlohmann::json{1.0, 2.0});
  const FeatureLayout& lay = fast.layout();
  for (size_t i = 0; i < plain.clips().size(); ++i) {
    const DatasetClip& orig = plain.clips()[i];
    const DatasetClip& same = fast.clips()[2 * i];
    const DatasetClip& copy = fast.clips()[2 * i + 1];
    INFO(orig.name);
    CHECK(same.name == orig.name);
    CHECK(copy.name == orig.name + "@2x");
    CHECK(rep.clips[2 * i + 1].speed == 2.0);
    CHECK(copy.category == orig.category);
    CHECK(split_part_of(fast.split(), copy.name) == split_part_of(plain.split(), orig.name));
    CHECK(std::memcmp(same.features.data(), orig.features.data(), orig.features.numel() * sizeof(float)) == 0);
    // played twice as fast: half the frames at the same rate, twice the forward speed (m/s)
    const int64_t T = orig.num_frames(), Tc = copy.num_frames();
    CHECK(std::abs(2 * Tc - T) <= 2);
    auto mean_speed = [&](const DatasetClip& c) {
      double v = 0;
      for (int64_t t = 0; t < c.num_frames(); ++t) v += std::fabs(c.features.data()[t * lay.dim + lay.root_velocity_offset]);
      return v / double(c.num_frames());
    };
    const double ratio = mean_speed(copy) / mean_speed(orig);
    CHECK(ratio > 1.8);
    CHECK(ratio < 2.2);
  }
  // the speed copies follow their originals into the parts (the held-out part's too)
  CHECK(fast.clip_indices(SplitPart::Eval).size() == 2 * plain.clip_indices(SplitPart::Eval).size());
  CHECK(speed_copy_name("walk", 1.0) == "walk");
  CHECK(speed_copy_name("walk", 1.25) == "walk@1.25x");
  for (const std::vector<double>& bad :
       {std::vector<double>{}, {0.0}, {-1.0}, {1.0, 1.0}, {1.25, 1.2500001}, {std::nan("")}}) {
    opt.speeds = bad;
    CHECK_THROWS_WITH_AS(prepare_dataset(human(), human(), files, opt), doctest::Contains("speed"), std::invalid_argument);
  }
}

TEST_CASE("prepare: bad inputs are refused by name") {
  test::ScopedTempDir dir("mf_test_dataset", "prepare_bad");
  const std::vector<std::string> files = write_synth_folder(dir, 3, "walk");
  PrepareOptions opt;
  opt.require_category = true;
  CHECK(contains(message_of([&] { prepare_dataset(human(), human(), files, opt); }), "has no category"));
  opt.require_category = false;
  opt.split = parse_split_option("ratio=1:0:0");
  opt.keep = {SplitPart::Eval};
  CHECK(contains(message_of([&] { prepare_dataset(human(), human(), files, opt); }), "no clip in the kept parts"));
  opt = PrepareOptions{};
  CHECK(contains(message_of([&] { prepare_dataset(human(), human(), {}, opt); }), "no BVH files"));
  write_text(dir.file("broken.bvh"), "HIERARCHY\nROOT Hips\n{\n");
  std::vector<std::string> with_bad = files;
  with_bad.push_back(dir.file("broken.bvh"));
  CHECK(contains(message_of([&] { prepare_dataset(human(), human(), with_bad, opt); }), "broken.bvh"));
  CHECK_THROWS_AS(parse_split_parts("source,nope"), std::invalid_argument);
  CHECK_THROWS_AS(parse_split_parts("source,"), std::invalid_argument);
  CHECK(parse_split_parts("target,eval") == std::vector<SplitPart>{SplitPart::Target, SplitPart::Eval});
}

// --- .npz ---

namespace {

uint16_t rd16(const std::string& b, size_t at) {
  REQUIRE(at + 2 <= b.size());
  uint16_t v;
  std::memcpy(&v, b.data() + at, 2);
  return v;
}
uint32_t rd32(const std::string& b, size_t at) {
  REQUIRE(at + 4 <= b.size());
  uint32_t v;
  std::memcpy(&v, b.data() + at, 4);
  return v;
}

struct ZipMember {
  std::string name;
  uint16_t method = 0;
  std::string data;  // uncompressed
};

// Parses a zip archive from its end record and central directory, checks each local header
// against its central entry, inflates and checks the CRC-32 of every member.
std::vector<ZipMember> parse_zip(const std::string& b) {
  REQUIRE(b.size() >= 22);
  const size_t eocd = b.size() - 22;  // the writer adds no comment
  REQUIRE(rd32(b, eocd) == 0x06054b50u);
  CHECK(rd16(b, eocd + 4) == 0);
  const uint16_t entries = rd16(b, eocd + 10);
  CHECK(rd16(b, eocd + 8) == entries);
  const uint32_t cd_size = rd32(b, eocd + 12), cd_offset = rd32(b, eocd + 16);
  CHECK(rd16(b, eocd + 20) == 0);
  CHECK(static_cast<size_t>(cd_offset) + cd_size == eocd);
  std::vector<ZipMember> out;
  size_t at = cd_offset, expect_local = 0;
  for (int i = 0; i < entries; ++i) {
    REQUIRE(rd32(b, at) == 0x02014b50u);
    const uint16_t flags = rd16(b, at + 8), method = rd16(b, at + 10);
    const uint32_t crc = rd32(b, at + 16), csize = rd32(b, at + 20), usize = rd32(b, at + 24);
    const uint16_t nlen = rd16(b, at + 28), xlen = rd16(b, at + 30), clen = rd16(b, at + 32);
    const uint32_t local = rd32(b, at + 42);
    ZipMember m;
    m.name = b.substr(at + 46, nlen);
    m.method = method;
    INFO("member " << m.name);
    CHECK((flags & 0x0800) != 0);  // UTF-8 names
    CHECK((flags & 0x0008) == 0);  // no data descriptor
    CHECK((method == 0 || method == 8));
    at += 46 + nlen + xlen + clen;
    // The local header repeats the central entry; members are back to back.
    CHECK(local == expect_local);
    REQUIRE(rd32(b, local) == 0x04034b50u);
    CHECK(rd16(b, local + 8) == method);
    CHECK(rd32(b, local + 14) == crc);
    CHECK(rd32(b, local + 18) == csize);
    CHECK(rd32(b, local + 22) == usize);
    const uint16_t lnlen = rd16(b, local + 26), lxlen = rd16(b, local + 28);
    CHECK(b.substr(local + 30, lnlen) == m.name);
    const size_t data_at = local + 30 + lnlen + lxlen;
    REQUIRE(data_at + csize <= cd_offset);
    expect_local = data_at + csize;
    if (method == 0) {
      CHECK(csize == usize);
      m.data = b.substr(data_at, usize);
    } else {
      m.data.assign(usize, '\0');
      z_stream zs;
      std::memset(&zs, 0, sizeof zs);
      REQUIRE(inflateInit2(&zs, -15) == Z_OK);
      zs.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(b.data() + data_at));
      zs.avail_in = csize;
      zs.next_out = reinterpret_cast<Bytef*>(m.data.data());
      zs.avail_out = usize;
      const int rc = inflate(&zs, Z_FINISH);
      CHECK(rc == Z_STREAM_END);
      CHECK(zs.total_out == usize);
      CHECK(zs.avail_in == 0);
      inflateEnd(&zs);
    }
    CHECK(static_cast<uint32_t>(::crc32(0, reinterpret_cast<const Bytef*>(m.data.data()), usize)) == crc);
    out.push_back(std::move(m));
  }
  CHECK(expect_local == cd_offset);
  return out;
}

struct NpyArray {
  std::string descr;
  std::vector<int64_t> shape;
  std::string data;
};

// Parses a .npy (format 1.0) header dict: 'descr', 'fortran_order' False, 'shape'.
NpyArray parse_npy(const std::string& b) {
  NpyArray a;
  REQUIRE(b.size() >= 10);
  REQUIRE(b.compare(0, 6, "\x93NUMPY") == 0);
  CHECK(b[6] == 1);
  CHECK(b[7] == 0);
  const size_t hlen = rd16(b, 8);
  CHECK((10 + hlen) % 64 == 0);
  REQUIRE(10 + hlen <= b.size());
  const std::string h = b.substr(10, hlen);
  CHECK(h.back() == '\n');
  const size_t d = h.find("'descr': '");
  REQUIRE(d != std::string::npos);
  a.descr = h.substr(d + 10, h.find('\'', d + 10) - (d + 10));
  CHECK(contains(h, "'fortran_order': False"));
  const size_t s = h.find("'shape': (");
  REQUIRE(s != std::string::npos);
  const std::string tuple = h.substr(s + 10, h.find(')', s) - (s + 10));
  std::stringstream ts(tuple);
  std::string item;
  while (std::getline(ts, item, ','))
    if (item.find_first_not_of(' ') != std::string::npos) a.shape.push_back(std::stoll(item));
  a.data = b.substr(10 + hlen);
  return a;
}

// '<U{n}' elements back to UTF-8 (ASCII and 2-byte sequences, enough for the test names).
std::vector<std::string> npy_strings(const NpyArray& a) {
  REQUIRE(a.descr.rfind("<U", 0) == 0);
  const size_t width = std::stoul(a.descr.substr(2));
  const size_t n = a.shape.empty() ? 1 : static_cast<size_t>(a.shape[0]);
  REQUIRE(a.data.size() == n * width * 4);
  std::vector<std::string> out;
  for (size_t i = 0; i < n; ++i) {
    std::string s;
    for (size_t k = 0; k < width; ++k) {
      uint32_t cp;
      std::memcpy(&cp, a.data.data() + (i * width + k) * 4, 4);
      if (cp == 0) break;
      if (cp < 0x80) {
        s += static_cast<char>(cp);
      } else {
        REQUIRE(cp < 0x800);
        s += static_cast<char>(0xC0 | (cp >> 6));
        s += static_cast<char>(0x80 | (cp & 0x3F));
      }
    }
    out.push_back(s);
  }
  return out;
}

}  // namespace

TEST_CASE("npz: the archive, CRCs, .npy headers and arrays are what numpy expects") {
  test::ScopedTempDir dir("mf_test_dataset", "npz");
  const Dataset d = make_dataset(7, {"walk_ünïcode"});
  const int D = d.layout().dim, W = d.raw_layout().width();
  for (bool compress : {true, false}) {
    INFO("compress " << compress);
    const std::string path = dir.file(compress ? "c.npz" : "s.npz");
    NpzExportOptions opt;
    opt.compress = compress;
    CHECK(export_dataset_npz(d, path, opt) == 7);
    const std::vector<ZipMember> members = parse_zip(read_bytes(path));
    std::map<std::string, NpyArray> arrays;
    for (const ZipMember& m : members) {
      REQUIRE(m.name.size() > 4);
      CHECK(m.name.substr(m.name.size() - 4) == ".npy");
      CHECK(arrays.count(m.name) == 0);
      if (!compress) CHECK(m.method == 0);
      arrays[m.name.substr(0, m.name.size() - 4)] = parse_npy(m.data);
    }
    if (compress) CHECK(std::any_of(members.begin(), members.end(), [](const ZipMember& m) { return m.method == 8; }));
    for (const DatasetClip& c : d.clips()) {
      INFO(c.name);
      REQUIRE(arrays.count("clips/" + c.name) == 1);
      const NpyArray& a = arrays["clips/" + c.name];
      CHECK(a.descr == "<f4");
      CHECK(a.shape == std::vector<int64_t>{c.num_frames(), D});
      REQUIRE(a.data.size() == sizeof(float) * c.features.numel());
      CHECK(std::memcmp(a.data.data(), c.features.data(), a.data.size()) == 0);
      CHECK(arrays.count("raw/" + c.name) == (c.has_raw() ? 1u : 0u));
      if (c.has_raw()) {
        const NpyArray& r = arrays["raw/" + c.name];
        CHECK(r.descr == "<f8");
        CHECK(r.shape == std::vector<int64_t>{c.num_frames(), W});
        REQUIRE(r.data.size() == sizeof(double) * c.raw.size());
        CHECK(std::memcmp(r.data.data(), c.raw.data(), r.data.size()) == 0);
      }
    }
    CHECK(npy_strings(arrays["layout_names"]) == d.layout().names);
    CHECK(arrays["layout_names"].shape == std::vector<int64_t>{D});
    CHECK(arrays["mean"].descr == "<f8");
    CHECK(std::memcmp(arrays["mean"].data.data(), d.stats().mean.data(), sizeof(double) * D) == 0);
    CHECK(std::memcmp(arrays["std"].data.data(), d.stats().std.data(), sizeof(double) * D) == 0);
    std::vector<std::string> names, cats, parts;
    for (size_t i = 0; i < d.clips().size(); ++i) {
      names.push_back(d.clips()[i].name);
      cats.push_back(d.clips()[i].category);
      parts.push_back(split_part_name(d.part_of(static_cast<int>(i))));
    }
    CHECK(npy_strings(arrays["clip_names"]) == names);
    CHECK(npy_strings(arrays["clip_categories"]) == cats);
    CHECK(npy_strings(arrays["clip_split"]) == parts);
    CHECK(arrays["clip_frames"].descr == "<i8");
    CHECK(arrays["clip_fps"].shape == std::vector<int64_t>{7});
    CHECK(npy_strings(arrays["split_eval"]) == d.split().eval);
    CHECK(npy_strings(arrays["raw_columns"]) == d.raw_layout().columns);
    CHECK(arrays["meta"].shape.empty());  // 0-d string
    const nlohmann::json meta = nlohmann::json::parse(npy_strings(arrays["meta"])[0]);
    CHECK(meta["character"] == "human");
    CHECK(meta["spec_hash"] == io::hex64(d.spec_hash()));
  }
  // Filters: only the eval clips, no raw tracks.
  NpzExportOptions opt;
  opt.part = SplitPart::Eval;
  opt.include_raw = false;
  const int n = export_dataset_npz(d, dir.file("eval.npz"), opt);
  CHECK(n == static_cast<int>(d.clip_indices(SplitPart::Eval).size()));
  int clips = 0;
  for (const ZipMember& m : parse_zip(read_bytes(dir.file("eval.npz")))) {
    clips += m.name.rfind("clips/", 0) == 0;
    CHECK(m.name.rfind("raw/", 0) != 0);
  }
  CHECK(clips == n);
}

TEST_CASE("npz: headers, empty arrays and writer misuse") {
  // 0-d, 1-d and 2-d shapes as numpy writes them; the data starts at a multiple of 64.
  CHECK(contains(npy_header("<f4", {}), "'shape': (), }"));
  CHECK(contains(npy_header("<f4", {3}), "'shape': (3,), }"));
  CHECK(contains(npy_header("<f8", {2, 5}), "'descr': '<f8', 'fortran_order': False, 'shape': (2, 5), }"));
  for (const auto& h : {npy_header("<f4", {}), npy_header("<i8", {123456789, 7})}) CHECK(h.size() % 64 == 0);

  test::ScopedTempDir dir("mf_test_dataset", "npz_misuse");
  const std::string path = dir.file("x.npz");
  {
    NpzWriter w(path);
    const float none[1] = {0};
    w.add("empty", none, {0, 4});
    w.add_strings("no_strings", {});
    CHECK(contains(message_of([&] { w.add("empty", none, {0}); }), "added twice"));
    CHECK_THROWS_AS(w.add("", none, {0}), std::invalid_argument);
    CHECK_THROWS_AS(w.add_strings("bad", {std::string("\xff\xfe")}), std::invalid_argument);
    CHECK_THROWS_AS(w.add("neg", none, {-1}), std::invalid_argument);
    w.finish();
    CHECK_THROWS_AS(w.add("late", none, {0}), std::invalid_argument);
  }
  const std::vector<ZipMember> m = parse_zip(read_bytes(path));
  REQUIRE(m.size() == 2);
  const NpyArray e = parse_npy(m[0].data);
  CHECK(e.shape == std::vector<int64_t>{0, 4});
  CHECK(e.data.empty());
  CHECK(parse_npy(m[1].data).descr == "<U1");
  // A writer dropped before finish() leaves nothing behind.
  const std::string dropped = dir.file("dropped.npz");
  {
    NpzWriter w(dropped);
    const double x[2] = {1, 2};
    w.add("x", x, {2});
  }
  CHECK_FALSE(fs::exists(dropped));
  int entries = 0;
  for (const auto& it : fs::directory_iterator(dir.path)) {
    (void)it;
    ++entries;
  }
  CHECK(entries == 1);
  CHECK(utf8_to_utf32("aé€😀", "t") == std::u32string{U'a', U'\u00e9', U'\u20ac', U'\U0001F600'});
  CHECK_THROWS_AS(utf8_to_utf32("\xc3", "t"), std::invalid_argument);      // cut short
  CHECK_THROWS_AS(utf8_to_utf32("\xc0\xaf", "t"), std::invalid_argument);  // overlong
}
