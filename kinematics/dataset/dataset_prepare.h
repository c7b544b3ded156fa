// Building one character's dataset from human BVH clips: read each clip on the source
// skeleton, resample, bring it to the target character, encode the features, and collect the
// clips with their category tags and the split (the engine of `moreflow prepare`).
//
// How a clip reaches the target (choose_prepare_route):
//   Same     the target is the source character (same spec hash): the clip is encoded as read.
//   Skeleton the target is another BVH skeleton (half-human): IkRetargeter's rotation copy (world
//            rotations through the rest-pose maps, root translation scaled; no optimisation).
//   Ik       the target is an MJCF robot (t1, spot, ...): IkRetargeter's differential IK.
// The raw track kept per clip is the target's own (BVH channels or qpos rows), so a clip can be
// written back out (motion_from_raw_track).
//
// Splits: the split is made over every input clip (so the human, half-human, t1 and spot datasets
// built from one folder with one --split agree), recorded whole in each dataset, and `keep`
// chooses which parts' clips the dataset holds (the human source domain keeps source + eval,
// the target domains keep target).
//
// Speeds (PrepareOptions::speeds, `prepare --speeds 1,1.25,1.5`): each kept clip is also added
// played s times faster for every s != 1 (read at s times its frame rate, then resampled to the
// dataset's rate: a clip of T frames gives about T / s), named "<clip>@<s>x", in the original's
// split part, before IK. It widens a target domain towards the speeds a source reaches (issue
// #15; the paper builds target sets larger and more varied than the source for this reason);
// `moreflow eval` reports how well a dataset covers the held-out source windows.
//
// Threads: clips are retargeted in parallel (one IkRetargeter per thread); the result does not
// depend on the thread count (each clip is a pure function of its input).
//
// Not here: the file format (dataset.h), the IK itself (ik.h), option parsing (cli/cmd_prepare.cpp).
#pragma once
#include <functional>
#include <string>
#include <vector>

#include "kinematics/dataset/dataset.h"
#include "kinematics/ik/ik.h"
#include "kinematics/dataset/splits.h"

namespace mf::kin {

enum class PrepareRoute { Same, Skeleton, Ik };
const char* prepare_route_name(PrepareRoute route);  // "same", "skeleton", "ik"
// Throws std::invalid_argument when the source is not a BVH skeleton character.
PrepareRoute choose_prepare_route(const LoadedCharacter& source, const LoadedCharacter& target);

// What one clip gave.
struct PrepareClipReport {
  std::string name, category, file;
  double speed = 1.0;              // PrepareOptions::speeds entry this clip was made at
  SplitPart part = SplitPart::Unassigned;
  int frames = 0;                  // at the dataset's fps
  double seconds = 0;              // frames / fps
  IkReport ik;                     // Skeleton and Ik routes (ee errors, limit hits, timing)
  double jerk_p99 = 0;             // the clip's per-frame largest body jerk, p99 (m/s^3)
  int jerk_frames_over = 0;        // frames above PrepareOptions::jerk_threshold
};

// Totals over the kept clips.
struct PrepareReport {
  PrepareRoute route = PrepareRoute::Same;
  std::vector<PrepareClipReport> clips;  // kept clips, in dataset order
  int skipped_clips = 0;                 // input clips of parts not kept
  int64_t frames = 0;
  double seconds = 0;                    // of motion
  // Over every primary end-effector sample of every kept clip (metres; Anchor tasks: of the
  // anchor-relative vector). Zero for the Same route.
  double ee_error_mean = 0, ee_error_p95 = 0, ee_error_max = 0;
  int64_t limit_hits = 0, joint_frames = 0, limit_violations = 0;
  int frames_with_penetration = 0;
  double max_stance_gap = 0;             // m, worst clip
  // The target motion's per-frame largest body jerk (kinematics/character/motion_jerk.h; every body, at
  // the dataset's fps) over every kept clip: frames with the stencil, those above
  // PrepareOptions::jerk_threshold, and the p50 / p99 (m/s^3).
  int64_t jerk_frames = 0, jerk_frames_over = 0;
  double jerk_p50 = 0, jerk_p99 = 0;
  double ik_cpu_seconds = 0;             // summed per-clip retarget() thread CPU time
  double wall_seconds = 0;               // whole build
  // IK frames per second per core: frames / ik_cpu_seconds (0 for the Same route).
  double ik_frames_per_second() const { return ik_cpu_seconds > 0 ? frames / ik_cpu_seconds : 0; }
};

struct PrepareOptions {
  double fps = 30.0;                  // every clip resampled to this rate (0: keep each clip's own)
  CategoryTable categories;           // clip name -> tag
  std::string default_category;       // for clips the table lacks
  bool require_category = false;      // throw for a clip the table lacks instead
  SplitRequest split;                 // over every input clip; None: no split
  std::vector<SplitPart> keep;        // parts whose clips the dataset holds (Source, Target, Eval,
                                      // Unassigned, Train, All); empty: all
  SplitPart stats_from = SplitPart::Train;
  bool keep_raw = true;
  int threads = 1;
  // Playback speeds, each kept clip once per entry (1 = as recorded); every entry finite, > 0,
  // distinct. Default: {1}.
  std::vector<double> speeds = {1.0};
  double jerk_threshold = 2000.0;     // m/s^3, the report's jerk count (eval's NAT threshold)
  // Called after each kept clip, from the calling thread, in dataset order.
  std::function<void(int done, int total, const PrepareClipReport& clip)> progress;
};

// Builds the target's dataset from BVH files of the source skeleton (see the header comment).
// Clip names are file stems (unique). Throws std::invalid_argument for a bad input (naming the
// clip or file), lets BvhError / SpecError through, and throws when no clip is kept.
Dataset prepare_dataset(const LoadedCharacter& source, const LoadedCharacter& target, const std::vector<std::string>& files,
                        const PrepareOptions& options, PrepareReport* report = nullptr);

// The dataset name of `clip` played at `speed`: the name itself at 1, else "<clip>@<speed>x"
// (speed in %g form: "walk@1.25x").
std::string speed_copy_name(const std::string& clip, double speed);

// "source,eval" -> {Source, Eval}; throws std::invalid_argument listing the names.
std::vector<SplitPart> parse_split_parts(const std::string& list);

}  // namespace mf::kin
