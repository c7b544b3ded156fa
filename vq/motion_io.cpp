// Tokenizer on motion files (see motion_io.h).
#include "vq/motion_io.h"

#include <cmath>
#include <stdexcept>

#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/qpos_npz.h"
#include "kinematics/character/robot_layouts.h"
#include "kinematics/dataset/resample.h"

namespace mf::vq {

namespace {
bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}
}  // namespace

kin::LoadedCharacter load_tokenizer_character(const LoadedTokenizer& tok, const kin::SpecSearchPaths& search) {
  const std::string name = tok.config.at("identity").value("character", "");
  if (name.empty()) throw std::runtime_error(tok.path + ": the tokenizer does not name its character");
  // $MOREFLOW_MODELS_ROOT is searched too (specs of real characters name files below it).
  return kin::load_character_by_name(name, kin::search_paths_with_env(search.roots));
}

kin::FeatureStats tokenizer_stats(const LoadedTokenizer& tok) {
  return kin::FeatureStats::from_json(tok.config.at("identity").at("stats"), tok.path);
}

double tokenizer_fps(const LoadedTokenizer& tok) { return tok.config.at("identity").value("fps", 30.0); }

kin::Motion read_character_motion(const kin::LoadedCharacter& lc, const std::string& path, double fps) {
  kin::Motion m = lc.character->read_motion_file(path);
  if (fps > 0 && std::fabs(fps - m.fps) > 1e-6 * fps) m = kin::resample_motion(*lc.character, m, fps);
  return m;
}

void write_character_motion(const kin::LoadedCharacter& lc, const kin::Motion& motion, const std::string& path,
                            const std::string& layout) {
  const kin::MotionFileFormat format = lc.character->motion_file_format();
  const auto* robot = dynamic_cast<const kin::MjcfCharacter*>(lc.character.get());
  if (robot && (!layout.empty() || ends_with(path, ".npz") || ends_with(path, ".pkl")))
    return kin::write_robot_motion(path, *robot, motion,
                                   layout.empty() ? kin::default_robot_layout(path) : kin::parse_robot_layout(layout));
  if (!robot && !layout.empty() && kin::parse_robot_layout(layout) != kin::RobotLayout::Moreflow)
    throw std::runtime_error(path + ": --layout " + layout + " is for robot (MJCF) characters; " + lc.character->name() +
                             " writes .bvh files");
  if (!ends_with(path, kin::motion_file_extension(format)))
    throw std::runtime_error(path + (format == kin::MotionFileFormat::Bvh ? ": skeleton characters write .bvh files"
                                                                          : ": MJCF characters write qpos .csv, .npz or .pkl files"));
  lc.character->write_motion_file(motion, path);
}

Tensor tokenizer_input(const LoadedTokenizer& tok, const kin::LoadedCharacter& lc, const kin::Motion& motion,
                       const std::string& what) {
  return tokenizer_input(tok, tokenizer_stats(tok), lc, motion, what);
}

Tensor tokenizer_input(const LoadedTokenizer& tok, const kin::FeatureStats& stats, const kin::LoadedCharacter& lc,
                       const kin::Motion& motion, const std::string& what) {
  const VqArch& arch = tok.model->arch;
  Tensor f = kin::encode_motion(*lc.character, motion, lc.contact);  // [T, D]
  if (f.size(1) != arch.input_dim)
    throw std::invalid_argument(what + ": " + std::to_string(f.size(1)) + " features per frame, the tokenizer expects " +
                                std::to_string(arch.input_dim));
  const int64_t fac = arch.downsample_factor();
  const int64_t T = f.size(0) / fac * fac;
  if (T < fac)
    throw std::invalid_argument(what + ": " + std::to_string(f.size(0)) + " frames, fewer than " + std::to_string(fac));
  Tensor n = kin::normalize_features(f.narrow0(0, T).contiguous(), stats);
  return n.transpose_last2().contiguous().reshape({1, arch.input_dim, T});
}

Reconstruction reconstruct_motion(const LoadedTokenizer& tok, const kin::LoadedCharacter& lc, const kin::Motion& motion,
                                  const std::string& what) {
  return reconstruct_motion(tok, tokenizer_stats(tok), lc, motion, what);
}

Reconstruction reconstruct_motion(const LoadedTokenizer& tok, const kin::FeatureStats& stats,
                                  const kin::LoadedCharacter& lc, const kin::Motion& motion, const std::string& what) {
  Reconstruction r;
  Tensor x = tokenizer_input(tok, stats, lc, motion, what);
  r.codes = tok.model->encode(x);
  Tensor y = tok.model->decode(r.codes);  // [1, D, T]
  const int64_t D = y.size(1), T = y.size(2);
  Tensor rows = kin::denormalize_features(y.reshape({D, T}).transpose_last2().contiguous(), stats);  // [T, D]
  Tensor ref = kin::denormalize_features(x.reshape({D, T}).transpose_last2().contiguous(), stats);
  r.motion = kin::decode_motion(*lc.character, rows, motion.fps, kin::trajectory_start(*lc.character, motion));
  const kin::FeatureLayout layout = kin::make_feature_layout(*lc.character);
  double sum = 0;
  int64_t terms = 0;
  for (int64_t t = 0; t < T; ++t)
    for (int b = 1; b < layout.num_bodies; ++b) {
      double sq = 0;
      for (int a = 0; a < 3; ++a) {
        const int c = layout.position_index(b, a);
        const double d = double(rows.data()[t * D + c]) - double(ref.data()[t * D + c]);
        sq += d * d;
      }
      sum += std::sqrt(sq);
      ++terms;
    }
  r.mpjpe_mm = terms ? 1000.0 * sum / terms : 0.0;
  return r;
}

}  // namespace mf::vq
