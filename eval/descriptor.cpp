// The morphology-agnostic window descriptor (see descriptor.h).
#include "eval/descriptor.h"

#include <cmath>
#include <stdexcept>

namespace mf::eval {

DescriptorSpec make_descriptor_spec(const kin::LoadedCharacter& source, const kin::LoadedCharacter& target) {
  DescriptorSpec s;
  s.source_leg = source.character->leg_length();
  s.target_leg = target.character->leg_length();
  s.source_height = source.character->standing_root_height();
  s.target_height = target.character->standing_root_height();
  for (double v : {s.source_leg, s.target_leg, s.source_height, s.target_height})
    if (!(v > 0)) throw std::invalid_argument("make_descriptor_spec: " + source.character->name() + " / " +
                                              target.character->name() + ": leg length and standing height must be > 0");
  s.columns = {"vx/leg", "vy/leg", "vz/leg", "wx", "wy", "wz", "z/height"};
  s.source_ee.family = s.target_ee.family = kin::ConditionFamily::LocalEE;
  const auto& src_ees = source.character->end_effectors();
  for (size_t e = 0; e < src_ees.size(); ++e) {
    kin::ConditionTerm t;
    try {
      t = kin::resolve_condition(target, "local-ee:" + src_ees[e].name);
    } catch (const std::exception&) {
      continue;  // no image on the target: left out on both sides
    }
    if (t.end_effectors.size() != 1) continue;
    s.source_ee.end_effectors.push_back(static_cast<int>(e));
    s.target_ee.end_effectors.push_back(t.end_effectors[0]);
    for (const char* axis : {".x", ".y", ".z"}) s.columns.push_back(src_ees[e].name + axis);
  }
  return s;
}

Eigen::MatrixXd window_descriptors(const DescriptorSpec& spec, bool target_side, const kin::Character& character,
                                   const kin::Motion& motion, const std::vector<int>& starts, int window) {
  const double leg = target_side ? spec.target_leg : spec.source_leg;
  const double height = target_side ? spec.target_height : spec.source_height;
  const kin::ConditionTerm& ee = target_side ? spec.target_ee : spec.source_ee;
  kin::ConditionTerm vel, z;
  vel.family = kin::ConditionFamily::RootVel;
  z.family = kin::ConditionFamily::WorldZ;
  Eigen::MatrixXd out(static_cast<Eigen::Index>(starts.size()), spec.dim());
  for (size_t n = 0; n < starts.size(); ++n) {
    const std::vector<double> v = kin::condition_window(character, motion, vel, starts[n], window);
    const std::vector<double> h = kin::condition_window(character, motion, z, starts[n], window);
    for (int j = 0; j < 3; ++j) out(n, j) = v[j] / leg;
    for (int j = 3; j < 6; ++j) out(n, j) = v[j];
    out(n, 6) = h[0] / height;
    if (!ee.end_effectors.empty()) {
      const std::vector<double> p = kin::condition_window(character, motion, ee, starts[n], window);
      for (size_t j = 0; j < p.size(); ++j) out(n, 7 + static_cast<Eigen::Index>(j)) = p[j];
    }
  }
  return out;
}

Standardizer Standardizer::fit(const Eigen::MatrixXd& x, double min_std) {
  if (x.rows() < 1) throw std::invalid_argument("Standardizer::fit: the reference set has no rows");
  Standardizer s;
  s.mean = x.colwise().mean();
  s.std = ((x.rowwise() - s.mean).array().square().colwise().sum() / double(x.rows())).sqrt().matrix();
  for (Eigen::Index j = 0; j < s.std.size(); ++j)
    if (!(s.std(j) >= min_std)) s.std(j) = 1.0;  // a constant column stays in its units
  return s;
}

Eigen::MatrixXd Standardizer::apply(const Eigen::MatrixXd& x) const {
  if (x.cols() != mean.size())
    throw std::invalid_argument("Standardizer::apply: " + std::to_string(x.cols()) + " columns, expected " +
                                std::to_string(mean.size()));
  return ((x.rowwise() - mean).array().rowwise() / std.array()).matrix();
}

Eigen::MatrixXd stack_rows(const std::vector<Eigen::MatrixXd>& parts, int cols) {
  Eigen::Index rows = 0;
  for (const auto& p : parts) rows += p.rows();
  Eigen::MatrixXd out(rows, cols);
  Eigen::Index r = 0;
  for (const auto& p : parts) {
    if (p.rows() == 0) continue;
    if (p.cols() != cols) throw std::invalid_argument("stack_rows: a part has " + std::to_string(p.cols()) + " columns, expected " + std::to_string(cols));
    out.middleRows(r, p.rows()) = p;
    r += p.rows();
  }
  return out;
}

}  // namespace mf::eval
