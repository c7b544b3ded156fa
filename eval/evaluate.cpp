// The evaluation driver (see evaluate.h).
#include "eval/evaluate.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <stdexcept>

#include "eval/alignment.h"
#include "eval/baseline_reference.h"
#include "eval/baseline_ik.h"
#include "eval/baseline_nn.h"
#include "eval/coverage.h"
#include "eval/descriptor.h"
#include "eval/diversity.h"
#include "eval/fid.h"
#include "kinematics/ik/ik.h"

namespace mf::eval {

namespace {

struct SourceClip {
  int index = 0;  // in the source dataset
  std::string name, category;
  kin::Motion motion;
  std::vector<int> starts;  // metric windows
};

// Per (row, clip): what the metrics need.
struct ClipMeasures {
  Eigen::MatrixXd descriptor;  // [windows, dim] raw
  Eigen::MatrixXd phi;         // [windows, cdim]
  Eigen::MatrixXd speed;       // [windows, 6] root-vel (column 0: forward speed vx), any condition
  NaturalnessReport nat;
  FieldReport field;
};

Eigen::MatrixXd condition_rows(const kin::Character& ch, const kin::Motion& m, const kin::ConditionTerm& term,
                               const std::vector<int>& starts, int window) {
  Eigen::MatrixXd out(static_cast<Eigen::Index>(starts.size()), term.dim());
  for (size_t n = 0; n < starts.size(); ++n) {
    if (term.dim() == 0) break;
    const std::vector<double> v = kin::condition_window(ch, m, term, starts[n], window);
    for (int j = 0; j < term.dim(); ++j) out(static_cast<Eigen::Index>(n), j) = v[j];
  }
  return out;
}

const kin::PairCondition& find_condition(const std::vector<kin::PairCondition>& set, const std::string& name) {
  for (const auto& c : set)
    if (c.name == name) return c;
  throw std::invalid_argument("condition '" + name + "' was not built");
}

const char* method_kind_name(EvalMethod::Kind k) {
  switch (k) {
    case EvalMethod::Kind::Ik: return "ik";
    case EvalMethod::Kind::Nn: return "nn";
    case EvalMethod::Kind::Flow: return "flow";
    case EvalMethod::Kind::Still: return "still";
    case EvalMethod::Kind::Tokenizer: return "tokenizer";
  }
  return "?";
}

std::vector<std::string> ordered_categories(const std::vector<SourceClip>& clips) {
  std::vector<std::string> cats;
  for (const char* c : {"locomotion", "upper-body"})
    for (const auto& s : clips)
      if (s.category == c) {
        cats.push_back(c);
        break;
      }
  for (const auto& s : clips)
    if (std::find(cats.begin(), cats.end(), s.category) == cats.end()) cats.push_back(s.category);
  return cats;
}

}  // namespace

EvalTable evaluate(const kin::Dataset& sds, const kin::LoadedCharacter& source, const std::vector<EvalTarget>& targets,
                   const std::vector<EvalMethod>& methods, const EvalOptions& o) {
  const kin::Character& sch = *source.character;
  const int W = o.window;
  if (W < 2 || o.window_stride < 1) throw std::invalid_argument("eval: window must be >= 2 and window stride >= 1");
  if (targets.empty()) throw std::invalid_argument("eval: no target dataset");
  // 1. the held-out clips, at most max_clips per category
  std::vector<SourceClip> clips;
  std::map<std::string, int> taken;
  for (int c : sds.clip_indices(kin::SplitPart::Eval)) {
    const kin::DatasetClip& dc = sds.clips()[c];
    if (o.max_clips > 0 && taken[dc.category] >= o.max_clips) continue;
    ++taken[dc.category];
    SourceClip s;
    s.index = c;
    s.name = dc.name;
    s.category = dc.category;
    s.motion = dataset_clip_motion(sch, sds, c);
    s.starts = kin::window_starts(static_cast<int>(s.motion.frames.size()), W, o.window_stride);
    clips.push_back(std::move(s));
  }
  if (clips.empty())
    throw std::invalid_argument("eval: " + sds.source_path() +
                                " has no eval clips (build the source dataset with prepare --keep source,eval)");
  // 2. flow models: which target each one serves
  for (const EvalMethod& m : methods)
    if (m.kind == EvalMethod::Kind::Flow || m.kind == EvalMethod::Kind::Tokenizer) {
      if (!m.run) throw std::invalid_argument("eval: model '" + m.label + "' is not loaded");
      const std::string in = m.run->pair.source_lc.character->name(), out = m.run->pair.target_lc.character->name();
      if (in != sch.name())
        throw std::invalid_argument("eval: model '" + m.label + "' (" + m.run->path + ") maps " + in + " -> " + out +
                                    ", but the source dataset is " + sch.name());
      bool found = false;
      for (const EvalTarget& t : targets) found |= t.character.character->name() == out;
      if (!found) throw std::invalid_argument("eval: model '" + m.label + "' outputs " + out + ", which no --target-data holds");
      flow::condition_index(*m.run, o.condition);  // throws listing the model's conditions
    }

  EvalTable table;
  table.condition = o.condition;
  table.guidance = o.guidance;
  table.seed = o.seed;
  table.categories = ordered_categories(clips);
  const kin::Pose standing_src = kin::ik_reference_pose(source);
  const std::vector<double> src_clear = ground_clearances(sch, standing_src);
  nlohmann::json per_target = nlohmann::json::array();

  for (const EvalTarget& target : targets) {
    const kin::Character& tch = *target.character.character;
    const DescriptorSpec spec = make_descriptor_spec(source, target.character);
    const std::vector<kin::PairCondition> cset = kin::build_condition_set(source, target.character, {o.condition});
    const kin::PairCondition& cond = find_condition(cset, o.condition);
    // the speed columns measure root-vel whatever the condition
    const std::vector<kin::PairCondition> vset = kin::build_condition_set(source, target.character, {"root-vel"});
    const kin::PairCondition& vel = find_condition(vset, "root-vel");
    const std::vector<double> tgt_clear = ground_clearances(tch, kin::ik_reference_pose(target.character));
    // field metrics: the target's feet paired with the source feet that drive them (none when the
    // target has no IK config: contact kept stays undefined), and each clip's source contacts
    std::vector<FootPair> pairs;
    const std::vector<FootPair> src_pairs = identity_foot_pairs(sch);
    std::vector<std::vector<uint8_t>> src_contact(clips.size()), src_self_contact(clips.size());
    // a skeleton's sole offset from its own clips: the held-out ones for the source, at most 64
    // of the target dataset's (its target split, else every clip) for a target
    std::vector<double> src_field_clear = src_clear, tgt_field_clear = tgt_clear;
    if (o.field_metrics) {
      if (!heights_from_geometry(sch)) {
        std::vector<kin::Motion> ms;
        for (const SourceClip& c : clips) ms.push_back(c.motion);
        src_field_clear = sole_clearances(sch, src_clear, ms);
      }
      if (!heights_from_geometry(tch)) {
        std::vector<int> idx = target.dataset.clip_indices(kin::SplitPart::Target);
        if (idx.empty())
          for (int c = 0; c < int(target.dataset.clips().size()); ++c) idx.push_back(c);
        if (idx.size() > 64) idx.resize(64);
        std::vector<kin::Motion> ms;
        for (int c : idx) ms.push_back(dataset_clip_motion(tch, target.dataset, c));
        tgt_field_clear = sole_clearances(tch, tgt_clear, ms);
      }
      try {
        pairs = ik_foot_pairs(source, target.character);
      } catch (const std::exception&) {
        pairs.clear();
      }
      for (size_t i = 0; i < clips.size(); ++i) {
        src_contact[i] = pair_source_contacts(sch, clips[i].motion, pairs, o.field.contact_height);
        src_self_contact[i] = pair_source_contacts(sch, clips[i].motion, src_pairs, o.field.contact_height);
      }
    }

    // source measures (the reference of FID and ALI)
    std::vector<ClipMeasures> ref(clips.size());
    for (size_t i = 0; i < clips.size(); ++i) {
      ref[i].descriptor = window_descriptors(spec, false, sch, clips[i].motion, clips[i].starts, W);
      ref[i].phi = condition_rows(sch, clips[i].motion, cond.source, clips[i].starts, W);
      ref[i].speed = condition_rows(sch, clips[i].motion, vel.source, clips[i].starts, W);
      ref[i].nat = naturalness(sch, clips[i].motion, src_clear, o.nat);
      if (o.field_metrics)
        ref[i].field = field_metrics(sch, clips[i].motion, src_field_clear, src_pairs, src_self_contact[i], o.field);
    }
    std::vector<Eigen::MatrixXd> all_d, all_phi;
    for (const auto& r : ref) all_d.push_back(r.descriptor), all_phi.push_back(r.phi);
    const Standardizer stdz = Standardizer::fit(stack_rows(all_d, spec.dim()));
    const Eigen::RowVectorXd sigma = alignment_scale(stack_rows(all_phi, cond.source.dim()));

    auto make_row = [&](const std::string& label, const std::vector<ClipMeasures>& rows) {
      TableRow row;
      row.method = label;
      row.target = tch.name();
      for (const std::string& cat : table.categories) {
        std::vector<Eigen::MatrixXd> sd, rd, sp, rp, sv, rv;
        NaturalnessReport nat;
        FieldReport field;
        CategoryMetrics m;
        for (size_t i = 0; i < clips.size(); ++i) {
          if (clips[i].category != cat) continue;
          ++m.clips;
          sd.push_back(ref[i].descriptor), rd.push_back(rows[i].descriptor);
          sp.push_back(ref[i].phi), rp.push_back(rows[i].phi);
          sv.push_back(ref[i].speed), rv.push_back(rows[i].speed);
          nat.add(rows[i].nat);
          field.add(rows[i].field);
        }
        const Eigen::MatrixXd S = stdz.apply(stack_rows(sd, spec.dim())), R = stdz.apply(stack_rows(rd, spec.dim()));
        m.windows = R.rows();
        const double nan = std::numeric_limits<double>::quiet_NaN();
        m.fid = S.rows() >= 2 && R.rows() >= 2 ? fid(S, R) : nan;
        m.div = diversity(R, o.div_pairs, o.seed);
        const Eigen::MatrixXd PS = stack_rows(sp, cond.source.dim()), PR = stack_rows(rp, cond.target.dim());
        m.ali = alignment(PS, PR, sigma);
        const Eigen::RowVectorXd fe = alignment_feature_error(PS, PR, sigma);
        m.ali_feature_error.assign(fe.data(), fe.data() + fe.size());
        const SpeedAgreement speed = speed_agreement(stack_rows(sv, vel.source.dim()).col(0),
                                                     stack_rows(rv, vel.target.dim()).col(0));
        m.speed_source = speed.source, m.speed = speed.output;
        m.speed_ratio = speed.ratio, m.speed_corr = speed.correlation;
        m.nat = nat.natural_percent();
        m.frames = nat.frames;
        m.slide = nat.slide, m.penetration = nat.penetration, m.jerk = nat.jerk, m.joint_limit = nat.joint_limit;
        m.jerk_p50 = percentile(nat.jerk_per_frame, 50), m.jerk_p99 = percentile(nat.jerk_per_frame, 99);
        m.jerk_p50_distal = percentile(nat.jerk_per_frame_distal, 50);
        m.jerk_p99_distal = percentile(nat.jerk_per_frame_distal, 99);
        m.jerk_p50_proximal = percentile(nat.jerk_per_frame_proximal, 50);
        m.jerk_p99_proximal = percentile(nat.jerk_per_frame_proximal, 99);
        if (o.field_metrics) {
          m.field_penetration = field.penetration_percent(), m.field_penetration_max = field.penetration_max;
          m.field_slide = field.slide_percent(), m.field_slide_max = field.slide_max;
          m.field_contact_kept = field.contact_kept_percent();
          m.field_joint_limit = field.joint_limit_percent();
          m.field_joint_velocity = field.joint_velocity_percent();
          m.field_joint_speed_max = field.has_joints ? field.joint_speed_max : std::numeric_limits<double>::quiet_NaN();
          m.field_self_collision = field.self_collision_percent();
        }
        row.metrics[cat] = m;
      }
      table.rows.push_back(std::move(row));
    };

    // the source row: the held-out clips measured as if they were the retargeted ones
    make_row("source", ref);

    // the target data's coverage of the source windows under c (coverage.h), and the NN baseline's pool
    std::unique_ptr<RetrievalPool> pool;
    nlohmann::json coverage = nullptr;
    if (cond.source.dim() > 0) {
      try {
        pool = std::make_unique<RetrievalPool>(build_retrieval_pool(target.dataset, tch, cond.target, W, o.nn_pool_stride));
      } catch (const std::invalid_argument&) {
        // no window fits: coverage stays null; an nn row, if asked for, fails below with the reason
      }
    }
    if (pool) {
      coverage = {{"radius_sigma", o.coverage_radius}};
      for (const std::string& cat : table.categories) {
        std::vector<Eigen::MatrixXd> phis;
        for (size_t i = 0; i < clips.size(); ++i)
          if (clips[i].category == cat) phis.push_back(ref[i].phi);
        const Eigen::VectorXd dist = nearest_pool_distance(*pool, stack_rows(phis, cond.source.dim()), sigma);
        coverage[cat] = {{"share", coverage_share(dist, o.coverage_radius)},
                         {"median_distance_sigma", percentile(std::vector<double>(dist.data(), dist.data() + dist.size()), 50)}};
      }
    }
    for (const EvalMethod& m : methods) {
      const bool uses_run = m.kind == EvalMethod::Kind::Flow || m.kind == EvalMethod::Kind::Tokenizer;
      if (uses_run && m.run->pair.target_lc.character->name() != tch.name()) continue;
      std::unique_ptr<IkBaseline> ik;
      if (m.kind == EvalMethod::Kind::Ik || m.kind == EvalMethod::Kind::Tokenizer) ik = std::make_unique<IkBaseline>(source, target.character);
      if (m.kind == EvalMethod::Kind::Nn && !pool)  // c = null: build_retrieval_pool says why it cannot
        pool = std::make_unique<RetrievalPool>(
            build_retrieval_pool(target.dataset, tch, cond.target, W, o.nn_pool_stride));
      std::vector<ClipMeasures> rows(clips.size());
      for (size_t i = 0; i < clips.size(); ++i) {
        if (o.progress)
          o.progress(m.label + " -> " + tch.name() + " " + std::to_string(i + 1) + "/" + std::to_string(clips.size()) +
                     " " + clips[i].name);
        kin::Motion out;
        if (m.kind == EvalMethod::Kind::Ik) {
          out = ik->retarget(clips[i].motion);
        } else if (m.kind == EvalMethod::Kind::Tokenizer) {
          out = tokenizer_roundtrip(*m.run, ik->retarget(clips[i].motion));
        } else if (m.kind == EvalMethod::Kind::Still) {
          out = still_motion(target.character, sch, clips[i].motion);
        } else if (m.kind == EvalMethod::Kind::Nn) {
          out = nn_retarget(sch, clips[i].motion, cond.source, *pool, tch, target.dataset, sigma).motion;
        } else {
          flow::RetargetOptions ro;
          ro.condition = o.condition;
          ro.guidance = std::isnan(m.guidance) ? o.guidance : m.guidance;
          ro.steps = o.steps;
          ro.sample = o.sample;
          ro.candidates = o.candidates;
          ro.stitching = flow::parse_stitching(m.stitching.empty() ? o.stitching : m.stitching);
          ro.seed = o.seed;
          out = flow::retarget_motion(*m.run, clips[i].motion, ro);
        }
        if (out.frames.size() != clips[i].motion.frames.size())
          throw std::runtime_error("eval: " + m.label + " gave " + std::to_string(out.frames.size()) + " frames for clip " +
                                   clips[i].name + " of " + std::to_string(clips[i].motion.frames.size()));
        rows[i].descriptor = window_descriptors(spec, true, tch, out, clips[i].starts, W);
        rows[i].phi = condition_rows(tch, out, cond.target, clips[i].starts, W);
        rows[i].speed = condition_rows(tch, out, vel.target, clips[i].starts, W);
        rows[i].nat = naturalness(tch, out, tgt_clear, o.nat);
        if (o.field_metrics) rows[i].field = field_metrics(tch, out, tgt_field_clear, pairs, src_contact[i], o.field);
      }
      make_row(m.label, rows);
    }
    per_target.push_back({{"character", tch.name()},
                          {"dataset", target.dataset.source_path()},
                          {"descriptor_columns", spec.columns},
                          {"condition_dim", cond.target.dim()},
                          {"condition_columns", cond.source.column_names(sch)},
                          {"nn_pool_windows", pool ? pool->size() : 0},
                          {"coverage", coverage},
                          {"field_foot_pairs", pairs.size()}});
  }
  nlohmann::json methods_j = nlohmann::json::array();
  for (const EvalMethod& m : methods)
    methods_j.push_back({{"label", m.label},
                         {"kind", method_kind_name(m.kind)},
                         {"run", m.run ? m.run->path : ""},
                         {"guidance", m.kind == EvalMethod::Kind::Flow ? nlohmann::json(std::isnan(m.guidance) ? o.guidance : m.guidance)
                                                                       : nlohmann::json(nullptr)},
                         {"stitching", m.kind == EvalMethod::Kind::Flow
                                           ? nlohmann::json(m.stitching.empty() ? o.stitching : m.stitching)
                                           : nlohmann::json(nullptr)}});
  table.meta = {{"source_dataset", sds.source_path()},
                {"source_character", sch.name()},
                {"source_clips", clips.size()},
                {"targets", per_target},
                {"methods", methods_j},
                {"window", W},
                {"window_stride", o.window_stride},
                {"nn_pool_stride", o.nn_pool_stride},
                {"div_pairs", o.div_pairs},
                {"steps", o.steps},
                {"sample", o.sample},
                {"candidates", o.candidates},
                {"thresholds",
                 {{"contact_height_m", o.nat.contact_height},
                  {"slide_speed_m_s", o.nat.slide_speed},
                  {"penetration_m", o.nat.penetration},
                  {"jerk_m_s3", o.nat.jerk},
                  {"joint_limit_tolerance", o.nat.joint_limit_tolerance}}},
                {"field_thresholds",
                 o.field_metrics ? nlohmann::json{{"contact_height_m", o.field.contact_height},
                                                  {"penetration_m", o.field.penetration},
                                                  {"slide_m_per_frame", o.field.slide},
                                                  {"contact_kept_m", o.field.contact_kept},
                                                  {"joint_limit_tolerance", o.field.joint_limit_tolerance},
                                                  {"joint_velocity_limit", o.field.joint_velocity_limit},
                                                  {"self_collision_depth_m", o.field.self_collision_depth}}
                                 : nlohmann::json(nullptr)}};
  return table;
}

}  // namespace mf::eval
