// Dataset splits and category tags. MoReFlow trains each character's tokenizer on unpaired
// motion: the human source domain uses one set of human clips, the target domains are made (by
// IK) from a different, larger set, and a held-out evaluation set is in neither (paper, App.
// A.5). A split is three disjoint lists of clip names, made either from name-list files or by a
// seeded ratio, and recorded in the dataset file (kinematics/dataset/dataset.h).
//
// The `--split` option text (parse_split_option):
//   ratio=S:T:E[,seed=N][,stratify=0|1]   shares of source / target / eval (normalised by their
//                                          sum), shuffled with seed N (default 0), per category
//                                          (default stratify=1)
//   source=FILE[,target=FILE][,eval=FILE]  name lists; when target (or else source) is omitted it
//                                          takes every clip not in another list
// Name-list files: one clip per line; blank lines and lines starting with '#' are skipped; a
// line that is a path ("mocap/x/walk_001.bvh") names the clip by its file stem ("walk_001").
//
// Category list files: CSV with a header row; the clip is named by a "name" or "clip" column,
// else by the stem of a "file" or "path" column; the tag is the "category" column. Both the
// real data's INDEX.csv (file,...,category,...) and a synthesiser's clips.csv fit. Aliases
// rename tags on read (e.g. {"actions": "upper-body"}).
//
// Not here: the dataset file itself (dataset.h); what the tags mean (conventionally
// "locomotion" and "upper-body", but any non-empty text is a tag).
#pragma once
#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace mf::kin {

// Three disjoint lists of clip names. `method` records how it was made ({"kind": "ratio",
// "ratios": [...], "seed": N, "stratify": b} or {"kind": "lists", "files": {...}}).
struct DatasetSplit {
  std::vector<std::string> source, target, eval;
  nlohmann::json method = nlohmann::json::object();
  bool empty() const { return source.empty() && target.empty() && eval.empty(); }
};

// Which part of a split a query is about. Train is every clip not in the eval list (source,
// target and clips the split does not name); All is every clip.
enum class SplitPart { All, Source, Target, Eval, Train, Unassigned };
const char* split_part_name(SplitPart part);  // "all", "source", "target", "eval", "train", "unassigned"
// Inverse of split_part_name; throws std::invalid_argument listing the valid names.
SplitPart parse_split_part(const std::string& name);

// Throws std::invalid_argument("<context>: clip 'x' is in both the source and the eval list")
// for a name in two lists or twice in one, or an empty name.
void validate_split(const DatasetSplit& split, const std::string& context);

// Where `name` is in `split`: Source, Target, Eval or Unassigned.
SplitPart split_part_of(const DatasetSplit& split, const std::string& name);

// A clip to split: its name and category tag ("" = untagged).
struct ClipTag {
  std::string name;
  std::string category;
};

struct SplitRatios {
  double source = 0, target = 0, eval = 0;  // >= 0, sum > 0; normalised by the sum
};

// Seeded ratio split. Clips are sorted by name (so the input order does not matter), grouped by
// category when `stratify` (each category split on its own, categories in sorted order), and
// shuffled with Rng(seed) (Fisher-Yates, Rng::below; category k uses stream split(k)). In each
// group of n clips: n_eval = round(n eval), n_source = round(n source), the rest go to target
// (n_source shrinks if the two rounded counts exceed n). Lists come out sorted by name.
// Throws std::invalid_argument for bad ratios or duplicate names.
DatasetSplit split_by_ratio(const std::vector<ClipTag>& clips, const SplitRatios& ratios, uint64_t seed,
                            bool stratify = true);

// Split from name lists. Every listed name must be one of `clip_names` (a typo fails naming the
// list and the name); lists must be disjoint. A missing target list takes every clip not in
// another list; else a missing source list does; a missing eval list is empty.
struct SplitLists {
  std::optional<std::vector<std::string>> source, target, eval;
  std::string source_origin = "source list", target_origin = "target list", eval_origin = "eval list";  // for messages
};
DatasetSplit split_by_lists(const std::vector<std::string>& clip_names, const SplitLists& lists);

// One name per line (see the header comment). Throws std::runtime_error naming the file when it
// cannot be read, or the line of a duplicate.
std::vector<std::string> read_name_list(const std::string& path);

// A parsed `--split` option (header comment).
struct SplitRequest {
  enum class Kind { None, Ratio, Lists } kind = Kind::None;
  SplitRatios ratios;
  uint64_t seed = 0;
  bool stratify = true;
  std::optional<std::string> source_file, target_file, eval_file;
};
// Throws std::invalid_argument("--split 'text': ...") naming the bad item.
SplitRequest parse_split_option(const std::string& text);
// Applies a request to the clips (reads the list files). Kind::None gives an empty split.
DatasetSplit make_split(const SplitRequest& request, const std::vector<ClipTag>& clips);

// --- categories ---

using CategoryTable = std::map<std::string, std::string>;  // clip name -> category tag

// Reads a category CSV (header comment); `aliases` rename tags. Throws std::runtime_error
// naming the file (and line) for a missing column, a row with too few fields, an empty name or
// tag, or one clip with two different tags.
CategoryTable read_category_csv(const std::string& path, const std::map<std::string, std::string>& aliases = {});

// The clip name of a file path: its stem ("a/b/walk_001.bvh" -> "walk_001").
std::string clip_name_from_path(const std::string& path);

// The tag of every file in order: its clip name and its category from `categories`, else
// `default_category` (or, with `require_category`, an error). Throws std::invalid_argument
// prefixed with `context` when two files give one clip name or a required category is missing.
std::vector<ClipTag> tag_clip_files(const std::string& context, const std::vector<std::string>& files,
                                    const CategoryTable& categories, const std::string& default_category,
                                    bool require_category);

}  // namespace mf::kin
