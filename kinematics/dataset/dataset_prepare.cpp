// prepare_dataset: human BVH clips -> one character's dataset (dataset_prepare.h has the routes,
// the split rule and the threading rule).
#include "kinematics/character/motion_jerk.h"
#include "kinematics/dataset/dataset_prepare.h"

#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <map>
#include <memory>
#include <stdexcept>

#include "kinematics/character/motion_features.h"
#include "kinematics/dataset/resample.h"
#include "kinematics/character/skeleton_character.h"

namespace mf::kin {

const char* prepare_route_name(PrepareRoute r) {
  switch (r) {
    case PrepareRoute::Same: return "same";
    case PrepareRoute::Skeleton: return "skeleton";
    case PrepareRoute::Ik: return "ik";
  }
  return "?";
}

PrepareRoute choose_prepare_route(const LoadedCharacter& source, const LoadedCharacter& target) {
  if (!source.character || !target.character) throw std::invalid_argument("prepare_dataset: character not loaded");
  if (source.character->motion_file_format() != MotionFileFormat::Bvh)
    throw std::invalid_argument("prepare_dataset: the source character '" + source.character->name() +
                                "' is not a BVH skeleton (the source clips are human BVH files)");
  if (&source == &target || character_spec_hash(source.spec) == character_spec_hash(target.spec)) return PrepareRoute::Same;
  if (dynamic_cast<const SkeletonCharacter*>(target.character.get())) return PrepareRoute::Skeleton;
  return PrepareRoute::Ik;
}

std::string speed_copy_name(const std::string& clip, double speed) {
  if (speed == 1.0) return clip;
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", speed);
  return clip + "@" + buf + "x";
}

std::vector<SplitPart> parse_split_parts(const std::string& list) {
  std::vector<SplitPart> out;
  size_t pos = 0;
  while (pos <= list.size()) {
    size_t comma = list.find(',', pos);
    if (comma == std::string::npos) comma = list.size();
    const std::string item = list.substr(pos, comma - pos);
    if (item.empty()) throw std::invalid_argument("split part list '" + list + "': empty item");
    out.push_back(parse_split_part(item));
    pos = comma + 1;
  }
  return out;
}

namespace {

bool part_kept(const std::vector<SplitPart>& keep, SplitPart p) {
  if (keep.empty()) return true;
  for (SplitPart k : keep) {
    if (k == SplitPart::All || k == p) return true;
    if (k == SplitPart::Train && p != SplitPart::Eval) return true;
  }
  return false;
}

// Appends `name` to the list of `part` (Unassigned: nowhere, as its original).
void add_to_part(DatasetSplit& split, SplitPart part, const std::string& name) {
  if (part == SplitPart::Source) split.source.push_back(name);
  else if (part == SplitPart::Target) split.target.push_back(name);
  else if (part == SplitPart::Eval) split.eval.push_back(name);
}

double quantile_sorted(const std::vector<double>& v, double q) {
  if (v.empty()) return 0;
  const double pos = q * static_cast<double>(v.size() - 1);
  const size_t i = static_cast<size_t>(pos);
  const double f = pos - static_cast<double>(i);
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}

// One clip's result before it joins the dataset.
struct Prepared {
  double fps = 0;
  Tensor features;
  std::vector<double> raw;
  IkReport ik;
  std::vector<double> jerk;  // [frames] the target motion's largest body jerk (NaN without a stencil)
  std::exception_ptr error;
};

}  // namespace

Dataset prepare_dataset(const LoadedCharacter& source, const LoadedCharacter& target, const std::vector<std::string>& files,
                        const PrepareOptions& opt, PrepareReport* report_out) {
  const std::string fn = "prepare_dataset";
  const auto wall0 = std::chrono::steady_clock::now();
  const PrepareRoute route = choose_prepare_route(source, target);
  const Character& src = *source.character;  // reads the BVH clips (choose_prepare_route checked)
  if (files.empty()) throw std::invalid_argument(fn + ": no BVH files");
  if (opt.fps < 0 || !std::isfinite(opt.fps))
    throw std::invalid_argument(fn + ": fps must be positive, or 0 to keep each clip's own");
  if (opt.threads < 1) throw std::invalid_argument(fn + ": threads must be at least 1");
  if (opt.speeds.empty()) throw std::invalid_argument(fn + ": speeds must name at least one playback speed");
  for (size_t k = 0; k < opt.speeds.size(); ++k) {
    const double v = opt.speeds[k];
    if (!(v > 0) || !std::isfinite(v) || v > 100)
      throw std::invalid_argument(fn + ": speed " + std::to_string(v) + " must be finite, > 0 and <= 100");
    for (size_t e = 0; e < k; ++e)  // the copies' names must differ ("%g": 1.25 and 1.2500001 would not)
      if (speed_copy_name("clip", opt.speeds[e]) == speed_copy_name("clip", v))
        throw std::invalid_argument(fn + ": speeds " + std::to_string(opt.speeds[e]) + " and " + std::to_string(v) +
                                    " give the same clip names (clip" + speed_copy_name("", v) + ")");
  }

  // Tags of every input clip, the split over all of them, then the kept ones.
  const std::vector<ClipTag> tags = tag_clip_files(fn, files, opt.categories, opt.default_category, opt.require_category);
  const DatasetSplit split = make_split(opt.split, tags);
  DatasetSplit recorded_split = split;  // plus the speed copies, each in its original's part
  std::vector<size_t> kept;
  PrepareReport rep;
  rep.route = route;
  for (size_t i = 0; i < tags.size(); ++i) {
    if (part_kept(opt.keep, split_part_of(split, tags[i].name))) kept.push_back(i);
    else ++rep.skipped_clips;
  }
  if (kept.empty()) throw std::invalid_argument(fn + ": the split leaves no clip in the kept parts");
  // One job per kept clip and speed, clip-major: the dataset order.
  struct Job {
    size_t file;   // index into files / tags
    double speed;
  };
  std::vector<Job> jobs;
  for (size_t fi : kept)
    for (double v : opt.speeds) jobs.push_back({fi, v});

  // One retargeter per thread (built up front, in order, so construction errors surface here).
  const int nthreads = std::max(1, std::min<int>(opt.threads, static_cast<int>(jobs.size())));
  std::vector<std::unique_ptr<IkRetargeter>> retargeters;
  if (route != PrepareRoute::Same) {
    const IkConfig cfg = make_ik_config(source, target);
    for (int k = 0; k < nthreads; ++k) retargeters.push_back(std::make_unique<IkRetargeter>(source, target, cfg));
  }

  DatasetBuilder builder(target);
  const int64_t total = static_cast<int64_t>(jobs.size());
  const int64_t chunk = 8 * nthreads;
  std::vector<Prepared> out(static_cast<size_t>(chunk));
  std::vector<double> all_errors, all_jerks;
  for (int64_t begin = 0; begin < total; begin += chunk) {
    const int64_t end = std::min(total, begin + chunk);
#pragma omp parallel for schedule(dynamic, 1) num_threads(nthreads)
    for (int64_t i = begin; i < end; ++i) {
      Prepared& p = out[static_cast<size_t>(i - begin)];
      p = Prepared{};
      try {
        const Job& job = jobs[static_cast<size_t>(i)];
        Motion m = src.read_motion_file(files[job.file]);
        const double out_fps = opt.fps > 0 ? opt.fps : m.fps;
        if (job.speed != 1.0) {
          // played `speed` times faster: the same frames read at speed x the rate, resampled to the dataset's
          m.fps *= job.speed;
          m = resample_motion(src, m, out_fps);
        } else if (opt.fps > 0 && std::fabs(m.fps - opt.fps) > 1e-6 * opt.fps) {
          // A BVH frame time is rounded text (0.0333333): within 1e-6 relative, the clip is at the nominal rate.
          m = resample_motion(src, m, opt.fps);
        }
        m.fps = out_fps;
        p.fps = m.fps;
        if (route == PrepareRoute::Same) {
          p.features = encode_motion(src, m, target.contact);
          if (opt.keep_raw) p.raw = src.motion_to_rows(m, MotionRows::RawTrack);
          p.jerk = largest_body_jerk(body_positions(src, m), int(m.frames.size()), src.num_bodies(), m.fps);
        } else {
          IkRetargeter& r = *retargeters[static_cast<size_t>(omp_get_thread_num())];
          IkResult res = r.retarget(m);
          res.motion.fps = m.fps;
          p.features = encode_motion(*target.character, res.motion, target.contact);
          const Character& tc = *target.character;
          p.jerk = largest_body_jerk(body_positions(tc, res.motion), int(res.motion.frames.size()), tc.num_bodies(), m.fps);
          // MJCF targets: the solver's own qpos rows (exact); skeleton targets have none.
          if (opt.keep_raw)
            p.raw = res.qpos.empty() ? tc.motion_to_rows(res.motion, MotionRows::RawTrack) : std::move(res.qpos);
          p.ik = std::move(res.report);
        }
      } catch (...) {
        p.error = std::current_exception();
      }
    }
    for (int64_t i = begin; i < end; ++i) {
      Prepared& p = out[static_cast<size_t>(i - begin)];
      const Job& job = jobs[static_cast<size_t>(i)];
      const size_t fi = job.file;
      if (p.error) {
        try {
          std::rethrow_exception(p.error);
        } catch (const std::exception& e) {
          throw std::runtime_error(files[fi] + (job.speed != 1.0 ? " (at speed " + speed_copy_name("", job.speed).substr(1) + ")" : "") +
                                   ": " + e.what());
        }
      }
      const ClipTag& tag = tags[fi];
      const std::string name = speed_copy_name(tag.name, job.speed);
      builder.add_clip(name, tag.category, p.fps, p.features, std::move(p.raw));
      PrepareClipReport c;
      c.name = name;
      c.category = tag.category;
      c.file = files[fi];
      c.speed = job.speed;
      c.part = split_part_of(split, tag.name);
      if (job.speed != 1.0) add_to_part(recorded_split, c.part, name);
      c.frames = static_cast<int>(p.features.size(0));
      c.seconds = c.frames / p.fps;
      all_errors.insert(all_errors.end(), p.ik.ee_errors.begin(), p.ik.ee_errors.end());
      p.ik.ee_errors.clear();
      p.ik.ee_errors.shrink_to_fit();
      c.ik = p.ik;
      c.jerk_p99 = percentile(p.jerk, 99);
      for (double j : p.jerk) {
        if (!std::isfinite(j)) continue;
        ++rep.jerk_frames;
        if (j > opt.jerk_threshold) ++c.jerk_frames_over;
      }
      rep.jerk_frames_over += c.jerk_frames_over;
      all_jerks.insert(all_jerks.end(), p.jerk.begin(), p.jerk.end());
      rep.frames += c.frames;
      rep.seconds += c.seconds;
      rep.limit_hits += c.ik.limit_hits;
      rep.joint_frames += c.ik.joint_frames;
      rep.limit_violations += c.ik.limit_violations;
      rep.frames_with_penetration += c.ik.frames_with_penetration;
      rep.max_stance_gap = std::max(rep.max_stance_gap, c.ik.max_stance_gap);
      rep.ik_cpu_seconds += c.ik.cpu_seconds > 0 ? c.ik.cpu_seconds : c.ik.seconds;
      rep.clips.push_back(std::move(c));
      p = Prepared{};
      if (opt.progress) opt.progress(static_cast<int>(i + 1), static_cast<int>(total), rep.clips.back());
    }
  }
  std::sort(all_errors.begin(), all_errors.end());
  double sum = 0;
  for (double v : all_errors) sum += v;
  rep.ee_error_mean = all_errors.empty() ? 0 : sum / static_cast<double>(all_errors.size());
  rep.ee_error_p95 = quantile_sorted(all_errors, 0.95);
  rep.ee_error_max = all_errors.empty() ? 0 : all_errors.back();
  rep.jerk_p50 = percentile(all_jerks, 50);
  rep.jerk_p99 = percentile(all_jerks, 99);

  builder.set_split(recorded_split);
  nlohmann::json keep = nlohmann::json::array();
  for (SplitPart k : opt.keep) keep.push_back(split_part_name(k));
  nlohmann::json provenance = {{"tool", "moreflow prepare"},
                               {"source_character", source.spec.origin()},
                               {"target_character", target.spec.origin()},
                               {"route", prepare_route_name(route)},
                               {"fps", opt.fps},
                               {"num_input_files", files.size()},
                               {"kept_parts", keep},
                               {"ee_error_mean_m", rep.ee_error_mean},
                               {"ee_error_p95_m", rep.ee_error_p95},
                               {"limit_hits", rep.limit_hits},
                               {"raw", opt.keep_raw}};
  if (opt.speeds != std::vector<double>{1.0}) provenance["speeds"] = opt.speeds;  // default datasets keep their bytes
  builder.set_provenance(std::move(provenance));
  Dataset d = builder.finish(opt.stats_from);
  rep.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  if (report_out) *report_out = std::move(rep);
  return d;
}

}  // namespace mf::kin
