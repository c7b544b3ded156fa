// Nearest-neighbour retrieval (see baseline_nn.h).
#include "eval/baseline_nn.h"

#include <algorithm>
#include <stdexcept>
#include <string>

#include "coupling/couple.h"
#include "kinematics/character/motion_features.h"

namespace mf::eval {

kin::Motion dataset_clip_motion(const kin::Character& character, const kin::Dataset& ds, int clip) {
  const kin::DatasetClip& c = ds.clips().at(static_cast<size_t>(clip));
  if (c.has_raw() && ds.raw_layout().kind != kin::RawTrackKind::None) return kin::motion_from_raw_track(character, ds, clip);
  return kin::decode_motion(character, c.features, c.fps);
}

RetrievalPool build_retrieval_pool(const kin::Dataset& ds, const kin::Character& character, const kin::ConditionTerm& term,
                                   int window, int stride) {
  if (term.dim() == 0)
    throw std::invalid_argument("nn baseline: the condition has no features (null): nothing to retrieve by");
  if (window < 1 || stride < 1) throw std::invalid_argument("nn baseline: window and stride must be >= 1");
  std::vector<int> clips = ds.clip_indices(kin::SplitPart::Target);
  if (clips.empty()) clips = ds.clip_indices(kin::SplitPart::Train);  // never the held-out eval clips
  RetrievalPool pool;
  pool.dim = term.dim();
  pool.window = window;
  for (int c : clips) {
    if (ds.clips()[c].num_frames() < window) continue;
    const kin::Motion m = dataset_clip_motion(character, ds, c);
    const TensorD phi = kin::condition_windows(character, m, term, window, stride);
    const std::vector<int> starts = kin::window_starts(static_cast<int>(m.frames.size()), window, stride);
    for (size_t n = 0; n < starts.size(); ++n) {
      pool.refs.push_back({c, starts[n]});
      for (int j = 0; j < pool.dim; ++j) pool.phi.push_back(static_cast<float>(phi.data()[n * pool.dim + j]));
    }
  }
  if (pool.refs.empty())
    throw std::invalid_argument("nn baseline: " + ds.source_path() + ": no target clip holds a " + std::to_string(window) +
                                "-frame window");
  return pool;
}

std::vector<int32_t> retrieve_nearest(const RetrievalPool& pool, const Eigen::MatrixXd& query, const Eigen::RowVectorXd& sigma) {
  if (query.cols() != pool.dim || sigma.size() != pool.dim)
    throw std::invalid_argument("retrieve_nearest: query has " + std::to_string(query.cols()) + " features, scale " +
                                std::to_string(sigma.size()) + ", the pool " + std::to_string(pool.dim));
  const int64_t N = query.rows(), M = pool.size(), d = pool.dim;
  std::vector<float> q(static_cast<size_t>(N * d)), t(pool.phi.size());
  for (int64_t n = 0; n < N; ++n)
    for (int64_t j = 0; j < d; ++j) q[n * d + j] = static_cast<float>(query(n, j) / sigma(j));
  for (int64_t m = 0; m < M; ++m)
    for (int64_t j = 0; j < d; ++j) t[m * d + j] = static_cast<float>(pool.phi[m * d + j] / sigma(j));
  return couple(q.data(), N, t.data(), M, d, CouplingMethod::NearestNeighbour);
}

std::vector<int> stitch_starts(int frames, int window, int stride) {
  std::vector<int> s;
  for (int a = 0; a + window <= frames; a += stride) s.push_back(a);
  if (s.empty() || s.back() + window < frames) s.push_back(std::max(0, frames - window));
  return s;
}

kin::Motion stitch_dataset_windows(const kin::Character& character, const kin::Dataset& ds,
                                   const std::vector<kin::WindowRef>& picks, const std::vector<int>& starts, int frames,
                                   int window, double fps, const kin::TrajectoryStart& start) {
  if (picks.size() != starts.size()) throw std::invalid_argument("stitch_dataset_windows: picks and starts differ in size");
  const int64_t D = ds.layout().dim, Tp = std::max(frames, window);
  std::vector<double> acc(static_cast<size_t>(Tp * D), 0.0), wsum(static_cast<size_t>(Tp), 0.0);
  for (size_t n = 0; n < picks.size(); ++n) {
    const Tensor& f = ds.clips().at(static_cast<size_t>(picks[n].clip)).features;  // [T_clip, D]
    for (int t = 0; t < window; ++t) {
      const double w = double(std::min(t + 1, window - t));
      const int64_t frame = starts[n] + t, src = picks[n].start + t;
      wsum[frame] += w;
      for (int64_t d = 0; d < D; ++d) acc[frame * D + d] += w * f.data()[src * D + d];
    }
  }
  TensorD blended = TensorD::empty({frames, D});
  for (int64_t t = 0; t < frames; ++t)
    for (int64_t d = 0; d < D; ++d) blended.data()[t * D + d] = acc[t * D + d] / wsum[t];
  return kin::decode_motion(character, blended, fps, start);
}

NnRetargetResult nn_retarget(const kin::Character& source_character, const kin::Motion& source_in,
                             const kin::ConditionTerm& source_term, const RetrievalPool& pool,
                             const kin::Character& target_character, const kin::Dataset& target_dataset,
                             const Eigen::RowVectorXd& sigma, int stride) {
  const int W = pool.window, T = static_cast<int>(source_in.frames.size());
  if (T == 0) throw std::invalid_argument("nn_retarget: the source motion has no frames");
  kin::Motion source = source_in;
  while (int(source.frames.size()) < W) source.frames.push_back(source.frames.back());  // pad a short clip
  NnRetargetResult r;
  r.starts = stitch_starts(static_cast<int>(source.frames.size()), W, stride > 0 ? stride : std::max(1, W / 2));
  Eigen::MatrixXd query(static_cast<Eigen::Index>(r.starts.size()), pool.dim);
  for (size_t n = 0; n < r.starts.size(); ++n) {
    const std::vector<double> phi = kin::condition_window(source_character, source, source_term, r.starts[n], W);
    for (int j = 0; j < pool.dim; ++j) query(static_cast<Eigen::Index>(n), j) = phi[j];
  }
  const std::vector<int32_t> idx = retrieve_nearest(pool, query, sigma);
  for (int32_t i : idx) r.picks.push_back(pool.refs[static_cast<size_t>(i)]);
  r.motion = stitch_dataset_windows(target_character, target_dataset, r.picks, r.starts, static_cast<int>(source.frames.size()),
                                    W, source.fps, kin::trajectory_start(source_character, source));
  r.motion.frames.resize(static_cast<size_t>(T));  // crop the padding
  return r;
}

}  // namespace mf::eval
