// Using a trained tokenizer on motion files: read a clip for the tokenizer's character (BVH for
// skeleton characters, qpos CSV for MJCF ones), turn it into the normalised channel-first input
// the model eats, tokenize it, decode tokens back to a motion, and write that motion out.
// The clip is encoded whole (the model is fully convolutional), cropped to a multiple of the
// downsampling factor (4 at down_t 2): T frames give T / 4 tokens.
#pragma once
#include <string>

#include "core/tensor.h"
#include "kinematics/character/character.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/character/spec.h"
#include "vq/load_tokenizer.h"

namespace mf::vq {

// The character a tokenizer was trained for (config identity.character), loaded by name; the
// search roots are `search` then $MOREFLOW_MODELS_ROOT.
kin::LoadedCharacter load_tokenizer_character(const LoadedTokenizer& tok, const kin::SpecSearchPaths& search = {});
// The normalisation statistics the tokenizer was trained with.
kin::FeatureStats tokenizer_stats(const LoadedTokenizer& tok);
double tokenizer_fps(const LoadedTokenizer& tok);

// A motion file for `lc`: .bvh (skeleton characters) or qpos .csv (MJCF), resampled to fps.
kin::Motion read_character_motion(const kin::LoadedCharacter& lc, const std::string& path, double fps);
// Writes .bvh (skeleton characters) or, for MJCF characters, the robot motion layout `layout`
// ("moreflow", "gmr", "beyondmimic"; kinematics/character/robot_layouts.h) in the container the
// extension names: empty `layout` = moreflow (qpos .csv, the .npz of qpos_npz.h), gmr for .pkl.
// Throws naming the path for another extension, an unknown layout or a non-moreflow layout of a
// skeleton character.
void write_character_motion(const kin::LoadedCharacter& lc, const kin::Motion& motion, const std::string& path,
                            const std::string& layout = "");

// Features of `motion` normalised and transposed: [1, D, T'] with T' = T rounded down to a
// multiple of the downsampling factor. Throws std::invalid_argument naming `what` when the
// clip is shorter than one factor or the feature width differs from the tokenizer's.
Tensor tokenizer_input(const LoadedTokenizer& tok, const kin::LoadedCharacter& lc, const kin::Motion& motion,
                       const std::string& what);
Tensor tokenizer_input(const LoadedTokenizer& tok, const kin::FeatureStats& stats, const kin::LoadedCharacter& lc,
                       const kin::Motion& motion, const std::string& what);

struct Reconstruction {
  IndexTensor codes;      // [1, T' / f]
  kin::Motion motion;     // decoded, T' frames, on the input's start trajectory
  double mpjpe_mm = 0;    // root-relative body positions against the input's, in mm
};
Reconstruction reconstruct_motion(const LoadedTokenizer& tok, const kin::LoadedCharacter& lc, const kin::Motion& motion,
                                  const std::string& what);
// The same with the normalisation statistics given (e.g. a flow run's copy of them) instead of
// the tokenizer's config.
Reconstruction reconstruct_motion(const LoadedTokenizer& tok, const kin::FeatureStats& stats,
                                  const kin::LoadedCharacter& lc, const kin::Motion& motion, const std::string& what);

}  // namespace mf::vq
