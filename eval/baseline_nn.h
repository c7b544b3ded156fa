// The nearest-neighbour retrieval baseline: every source window is replaced by the window of
// the TARGET dataset (its target-split clips; every non-eval clip when it has none) whose condition
// features are closest, then the picked windows are stitched into one clip the way
// flow/retarget.cpp stitches decoded windows:
//   windows of W frames starting 0, stride, 2 stride, ... plus one ending at the last frame
//   (stitch_starts); the picked windows' feature frames (motion_features.h, not normalised) are
//   blended where windows overlap with triangular weights w(t) = min(t + 1, W - t); the root
//   trajectory is integrated once over the blended clip from the source's start position and
//   heading (kin::decode_motion). A clip shorter than W is padded with its last frame.
// Distance: squared Euclidean on Phi(x, c) divided per feature by sigma (the source windows'
// standard deviation, alignment_scale), through coupling/'s NN (couple(..., nn)).
// Not here: the metrics. It retrieves whole windows, so it can only replay target motion: it
// is natural by construction and keeps c only as well as the pool covers it.
#pragma once
#include <Eigen/Core>
#include <cstdint>
#include <vector>

#include "kinematics/character/conditions.h"
#include "kinematics/dataset/dataset.h"

namespace mf::eval {

struct RetrievalPool {
  std::vector<kin::WindowRef> refs;  // [M] clip and start frame in the target dataset
  std::vector<float> phi;            // [M, dim] raw condition features, row-major
  int dim = 0;
  int window = 32;
  int64_t size() const { return static_cast<int64_t>(refs.size()); }
};

// The clip as a motion: its raw track when it has one, else its features decoded.
kin::Motion dataset_clip_motion(const kin::Character& character, const kin::Dataset& dataset, int clip);

// Every `stride`-th window of the dataset's target-split clips (when there are none, every clip
// outside the eval part: the held-out clips are never retrieved).
// Throws std::invalid_argument when the term has no features (null) or no window fits.
RetrievalPool build_retrieval_pool(const kin::Dataset& dataset, const kin::Character& character,
                                   const kin::ConditionTerm& term, int window = 32, int stride = 4);

// Index into pool.refs of the nearest pool window for each query row [N, dim].
std::vector<int32_t> retrieve_nearest(const RetrievalPool& pool, const Eigen::MatrixXd& query,
                                      const Eigen::RowVectorXd& sigma);

// Window starts for stitching a T-frame clip (T >= window): 0, stride, ..., T - window.
std::vector<int> stitch_starts(int frames, int window, int stride);

// The triangular cross-fade of the dataset windows picks[n] placed at starts[n] -> T frames
// of features decoded on `character` from `start`.
kin::Motion stitch_dataset_windows(const kin::Character& character, const kin::Dataset& dataset,
                                   const std::vector<kin::WindowRef>& picks, const std::vector<int>& starts, int frames,
                                   int window, double fps, const kin::TrajectoryStart& start);

struct NnRetargetResult {
  kin::Motion motion;               // on the target character, same frame count as the source
  std::vector<int> starts;          // [N] source window starts
  std::vector<kin::WindowRef> picks;  // [N] the retrieved target windows
};
// One source clip -> the target character by retrieval (see the header comment). stride 0: W/2.
NnRetargetResult nn_retarget(const kin::Character& source_character, const kin::Motion& source,
                             const kin::ConditionTerm& source_term, const RetrievalPool& pool,
                             const kin::Character& target_character, const kin::Dataset& target_dataset,
                             const Eigen::RowVectorXd& sigma, int stride = 0);

}  // namespace mf::eval
