// IK retargeting, part 2: the solver. Per frame of an MJCF target: warm start from the previous
// frame, Gauss-Newton steps on the weighted task least squares with joint-limit and velocity
// boxes (ik_box_qp), self-collision rounds, the ground rule, then the metrics. Skeleton targets
// take the source's world rotations through the rest-pose maps (no optimisation). The tasks and
// targets come from kinematics/ik/ik_tasks.cpp; the math of each piece sits over its function.
//
// Memory: every buffer is sized in the constructor (nv, nq, task counts) or once per clip
// (targets, output); the per-frame loop does not allocate (the contact list is reserved).
#include <mujoco/mujoco.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <limits>
#include <stdexcept>

#include "kinematics/ik/ik.h"
#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/rotation.h"
#include "kinematics/character/skeleton_character.h"

namespace mf::kin {

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kStanceTolerance = 0.01;  // m: a stance foot within this of the ground touches it (issue 4)

double thread_cpu_seconds() {
  timespec ts;
  if (clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts) != 0) return 0;
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// In-place Cholesky A = L L^T of an SPD [n, n] row-major matrix (lower triangle holds L).
// Returns false when a pivot is not positive.
bool cholesky_factor(int n, double* A) {
  for (int j = 0; j < n; ++j) {
    double d = A[j * n + j];
    for (int k = 0; k < j; ++k) d -= A[j * n + k] * A[j * n + k];
    if (!(d > 0)) return false;
    const double ljj = std::sqrt(d);
    A[j * n + j] = ljj;
    const double inv = 1.0 / ljj;
    for (int i = j + 1; i < n; ++i) {
      double s = A[i * n + j];
      for (int k = 0; k < j; ++k) s -= A[i * n + k] * A[j * n + k];
      A[i * n + j] = s * inv;
    }
  }
  return true;
}
// x <- (L L^T)^-1 x with L from cholesky_factor.
void cholesky_solve(int n, const double* L, double* x) {
  for (int i = 0; i < n; ++i) {
    double s = x[i];
    for (int k = 0; k < i; ++k) s -= L[i * n + k] * x[k];
    x[i] = s / L[i * n + i];
  }
  for (int i = n - 1; i >= 0; --i) {
    double s = x[i];
    for (int k = i + 1; k < n; ++k) s -= L[k * n + i] * x[k];
    x[i] = s / L[i * n + i];
  }
}

// Dofs that move MuJoCo body b: the dofs of b and of every ancestor, ascending.
std::vector<int> dof_chain(const mjModel* m, int b) {
  std::vector<int> dofs;
  for (; b > 0; b = m->body_parentid[b])
    for (int k = 0; k < m->body_dofnum[b]; ++k) dofs.push_back(m->body_dofadr[b] + k);
  std::sort(dofs.begin(), dofs.end());
  return dofs;
}

// Sorted union of two sorted dof lists into out (capacity >= nv); returns its length.
int merge_chains(const std::vector<int>& a, const std::vector<int>& b, int* out) {
  size_t i = 0, j = 0;
  int n = 0;
  while (i < a.size() || j < b.size()) {
    if (j == b.size() || (i < a.size() && a[i] < b[j])) out[n++] = a[i++];
    else if (i == a.size() || b[j] < a[i]) out[n++] = b[j++];
    else out[n++] = a[i++], ++j;
  }
  return n;
}

// jacp[:, dof] += sign * d(point)/d(qvel_dof), jacr[:, dof] += sign * d(omega)/d(qvel_dof) for the
// dofs of `chain` (the chain of the body the point is fixed to); [3, nv] row-major. Hinge: omega
// col a, point col a x (p - anchor); slide: point col a; free: linear world e_i, angular
// R_body e_i (MuJoCo's body-frame angular dofs) about the body origin; ball: R_body e_i about the
// anchor.
void add_point_jacobian(const mjModel* m, const mjData* d, const std::vector<int>& chain, const double* p, double sign,
                        double* jacp, double* jacr) {
  const int nv = m->nv;
  for (int dof : chain) {
    const int jnt = m->dof_jntid[dof];
    double a[3], x[3];
    bool linear = false;
    switch (m->jnt_type[jnt]) {
      case mjJNT_HINGE:
        for (int k = 0; k < 3; ++k) a[k] = d->xaxis[3 * jnt + k], x[k] = d->xanchor[3 * jnt + k];
        break;
      case mjJNT_SLIDE:
        for (int k = 0; k < 3; ++k) a[k] = d->xaxis[3 * jnt + k];
        linear = true;
        break;
      case mjJNT_FREE: {
        const int i = dof - m->jnt_dofadr[jnt], body = m->jnt_bodyid[jnt];
        if (i < 3) {
          for (int k = 0; k < 3; ++k) a[k] = k == i ? 1.0 : 0.0;
          linear = true;
        } else {
          for (int k = 0; k < 3; ++k) a[k] = d->xmat[9 * body + 3 * k + (i - 3)], x[k] = d->xpos[3 * body + k];
        }
        break;
      }
      default: {  // ball
        const int i = dof - m->jnt_dofadr[jnt], body = m->jnt_bodyid[jnt];
        for (int k = 0; k < 3; ++k) a[k] = d->xmat[9 * body + 3 * k + i], x[k] = d->xanchor[3 * jnt + k];
        break;
      }
    }
    if (linear) {
      if (jacp)
        for (int k = 0; k < 3; ++k) jacp[k * nv + dof] += sign * a[k];
      continue;
    }
    const double r[3] = {p[0] - x[0], p[1] - x[1], p[2] - x[2]};
    if (jacp) {
      jacp[0 * nv + dof] += sign * (a[1] * r[2] - a[2] * r[1]);
      jacp[1 * nv + dof] += sign * (a[2] * r[0] - a[0] * r[2]);
      jacp[2 * nv + dof] += sign * (a[0] * r[1] - a[1] * r[0]);
    }
    if (jacr)
      for (int k = 0; k < 3; ++k) jacr[k * nv + dof] += sign * a[k];
  }
}

// H[cols, cols] += w_r J_r^T J_r and g[cols] += w_r J_r^T e_r over the rows r of J [rows, nv]
// (only the columns in `cols` are nonzero).
void accumulate_rows(int nv, const int* cols, int ncols, const double* J, int rows, const double* e, const double* w,
                     double* H, double* g) {
  for (int r = 0; r < rows; ++r) {
    const double* Jr = J + r * nv;
    const double wr = w[r];
    if (wr == 0) continue;
    for (int a = 0; a < ncols; ++a) {
      const int ca = cols[a];
      const double ja = wr * Jr[ca];
      if (ja == 0) continue;
      g[ca] += ja * e[r];
      double* Hrow = H + ca * nv;
      for (int b = 0; b < ncols; ++b) Hrow[cols[b]] += ja * Jr[cols[b]];
    }
  }
}

double quantile_sorted(const std::vector<double>& v, double q) {
  if (v.empty()) return 0;
  const double pos = q * (v.size() - 1);
  const size_t i = static_cast<size_t>(pos);
  const double f = pos - i;
  return i + 1 < v.size() ? v[i] * (1 - f) + v[i + 1] * f : v[i];
}

// sum |x(t+1) - 2 x(t) + x(t-1)| of the output over the same of the targets, primary tasks.
double jitter_ratio(const IkConfig& cfg, const std::vector<Eigen::Vector3d>& out, const std::vector<Eigen::Vector3d>& target,
                    int T) {
  const int P = static_cast<int>(cfg.points.size());
  double so = 0, st = 0;
  for (int i = 0; i < P; ++i) {
    if (!cfg.points[i].primary) continue;
    for (int t = 1; t + 1 < T; ++t) {
      const size_t a = static_cast<size_t>(t - 1) * P + i, b = a + P, c = b + P;
      so += (out[c] - 2 * out[b] + out[a]).norm();
      st += (target[c] - 2 * target[b] + target[a]).norm();
    }
  }
  return st > 0 ? so / st : (so > 0 ? std::numeric_limits<double>::infinity() : 1.0);
}

}  // namespace

int ik_box_qp(int n, const double* H, const double* g, const double* lo, const double* hi, double* x, double* work,
              int* state) {
  double* A = work;        // [n, n] factor of the working-set system
  double* xn = A + n * n;  // [n] working-set minimiser
  double* grad = xn + n;   // [n] H x - g
  const double eps = 1e-12;
  for (int i = 0; i < n; ++i) {
    x[i] = std::min(std::max(0.0, lo[i]), hi[i]);
    state[i] = 0;
  }
  int solves = 0;
  const int max_iter = 3 * n + 10;
  for (int it = 0; it < max_iter; ++it) {
    // Working set W (state != 0) fixed at its bounds: solve H_FF x_F = g_F - H_FW x_W.
    for (int i = 0; i < n; ++i) {
      if (state[i] != 0) {
        for (int j = 0; j < n; ++j) A[i * n + j] = 0, A[j * n + i] = 0;
        A[i * n + i] = 1;
        xn[i] = x[i];
        continue;
      }
      double r = g[i];
      for (int j = 0; j < n; ++j) {
        if (state[j] != 0) {
          r -= H[i * n + j] * x[j];
        } else {
          A[i * n + j] = H[i * n + j];
        }
      }
      xn[i] = r;
    }
    if (!cholesky_factor(n, A)) {
      for (int i = 0; i < n; ++i) x[i] = 0;
      return -1;
    }
    cholesky_solve(n, A, xn);
    ++solves;
    // Step from x toward xn until the first free variable meets a bound.
    double alpha = 1;
    int block = -1, side = 0;
    for (int i = 0; i < n; ++i) {
      if (state[i] != 0) continue;
      const double dx = xn[i] - x[i];
      if (xn[i] < lo[i] - eps && dx < 0) {
        const double a = (lo[i] - x[i]) / dx;
        if (a < alpha) alpha = a, block = i, side = -1;
      } else if (xn[i] > hi[i] + eps && dx > 0) {
        const double a = (hi[i] - x[i]) / dx;
        if (a < alpha) alpha = a, block = i, side = 1;
      }
    }
    alpha = std::max(0.0, alpha);
    for (int i = 0; i < n; ++i)
      if (state[i] == 0) x[i] += alpha * (xn[i] - x[i]);
    if (block >= 0) {
      x[block] = side < 0 ? lo[block] : hi[block];
      state[block] = side;
      continue;
    }
    // Minimiser on the working set: release the bound whose multiplier has the wrong sign.
    for (int i = 0; i < n; ++i) {
      double s = -g[i];
      for (int j = 0; j < n; ++j) s += H[i * n + j] * x[j];
      grad[i] = s;
    }
    int release = -1;
    double worst = 1e-10;
    for (int i = 0; i < n; ++i) {
      const double v = state[i] < 0 ? -grad[i] : state[i] > 0 ? grad[i] : 0;  // > 0: moving inward lowers the cost
      if (v > worst) worst = v, release = i;
    }
    if (release < 0) break;
    state[release] = 0;
  }
  for (int i = 0; i < n; ++i) x[i] = std::min(std::max(x[i], lo[i]), hi[i]);
  return solves;
}

void ik_point_jacobian(const MjcfModel& model, const MjcfData& data, int mj_body, const Eigen::Vector3d& point,
                       double* jacp, double* jacr) {
  const mjModel* m = model.raw();
  if (mj_body < 0 || mj_body >= m->nbody)
    throw std::invalid_argument("ik_point_jacobian: body " + std::to_string(mj_body) + " out of range [0, " +
                                std::to_string(m->nbody) + ")");
  if (jacp) std::fill(jacp, jacp + 3 * m->nv, 0.0);
  if (jacr) std::fill(jacr, jacr + 3 * m->nv, 0.0);
  const std::vector<int> chain = dof_chain(m, mj_body);
  add_point_jacobian(m, data.raw(), chain, point.data(), 1.0, jacp, jacr);
}

// ------------------------------------------------------------------------------------------------

struct IkRetargeter::Impl {
  const LoadedCharacter* source = nullptr;
  const LoadedCharacter* target = nullptr;
  IkConfig cfg;
  const MjcfCharacter* mc = nullptr;            // MJCF target, else null
  const SkeletonCharacter* sk_target = nullptr;  // skeleton target, else null

  // --- MJCF state ---
  std::unique_ptr<MjcfData> data;
  int nq = 0, nv = 0;
  int root_mjbody = -1, root_qpos = -1, root_dof = -1;  // root_qpos/dof -1: fixed base
  // Per dof: box limits (hinge/slide), qpos index (-1: free/ball), joint dof (gets posture/smoothing).
  std::vector<double> dof_lower, dof_upper;
  std::vector<int> dof_qpos;
  std::vector<uint8_t> dof_is_joint;
  std::vector<int> ball_dof, ball_qpos;  // ball joints: first dof, first qpos
  std::vector<int> limited_qpos;         // qpos of each limited hinge/slide joint
  std::vector<double> limited_lo, limited_hi;
  // Per task: MuJoCo body (and site, -1 for a body point) of the tracked point, chains.
  struct PointRef {
    int mjbody = -1, site = -1;
  };
  std::vector<PointRef> point_ref, anchor_ref, orient_ref;
  std::vector<std::vector<int>> point_cols;   // union chain (with the anchor's)
  std::vector<std::vector<int>> body_chain;   // [nbody] dofs moving each MuJoCo body
  std::vector<int> root_cols;
  std::vector<int> foot_mjbody;               // robot feet for the ground task (unique)
  std::vector<int> stance_mjbody;             // [P] MuJoCo body of a stance task's target (-1: not a stance task)
  // The ground rule's bodies: the feet and the stance tasks' targets (unique), their lowest geom
  // heights (measured once per evaluation: a mesh foot costs a pass over its vertices), and
  // where the stance tasks and the feet sit in that list.
  std::vector<int> ground_body, stance_ground, foot_ground;  // [G], [P] (-1: none), [feet]
  std::vector<double> ground_body_z;                         // [G]
  // Scratch, [nv] or [nv, nv] / [3, nv].
  std::vector<double> H, g, dq, lo, hi, qp_work, J, e, w, q_prev, q_first;  // q_first: [nq] a collision round's start
  std::vector<int> qp_state, merged;
  std::vector<MjcfContact> contacts;

  // --- skeleton target ---
  std::vector<int> skel_source_body;          // [target bodies] matching source body or -1
  std::vector<Eigen::Quaterniond> skel_map;   // [target bodies] R_src_rest^T Q_src Q_tgt^T R_tgt_rest

  void init();
  void init_skeleton();
  IkResult retarget(const Motion& motion);
  IkResult retarget_skeleton(const Motion& motion, const IkTargets& targets, std::vector<Eigen::Vector3d>& tracked);

  // MJCF helpers (after mj_kinematics on data).
  Eigen::Vector3d point_position(const PointRef& r) const {
    const mjData* d = data->raw();
    const double* p = r.site >= 0 ? d->site_xpos + 3 * r.site : d->xpos + 3 * r.mjbody;
    return {p[0], p[1], p[2]};
  }
  Eigen::Matrix3d point_rotation(const PointRef& r) const {
    const mjData* d = data->raw();
    const double* R = r.site >= 0 ? d->site_xmat + 9 * r.site : d->xmat + 9 * r.mjbody;
    return Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(R);
  }
  PointRef ref_of(int character_body) const { return {mc->mujoco_body(character_body), mc->mujoco_site(character_body)}; }

  // One Gauss-Newton step toward the frame's targets; returns max |dq| (or -1 if rejected).
  double step(const IkTargets& tg, int t, bool velocity_box, double dt, int ncontacts);
  // Height of the unilateral ground task's plane (0; the stance foot's height during the
  // stance rounds of retarget()).
  double ground_level = 0;
  void build_tasks(const IkTargets& tg, int t, int ncontacts);
};


void IkRetargeter::Impl::init() {
  mc = dynamic_cast<const MjcfCharacter*>(target->character.get());
  sk_target = dynamic_cast<const SkeletonCharacter*>(target->character.get());
  if (!mc && !sk_target)
    throw std::invalid_argument("IkRetargeter: target '" + target->character->name() +
                                "' is neither an MJCF nor a skeleton character");
  if (sk_target) {
    init_skeleton();
    return;
  }
  const MjcfModel& model = mc->model();
  const mjModel* m = model.raw();
  data = std::make_unique<MjcfData>(model);
  nq = m->nq;
  nv = m->nv;
  const MjcfPoseMap& map = mc->pose_map();
  root_mjbody = map.root_body;
  root_qpos = map.root_qpos;
  root_dof = -1;
  dof_lower.assign(nv, -kInf);
  dof_upper.assign(nv, kInf);
  dof_qpos.assign(nv, -1);
  dof_is_joint.assign(nv, 0);
  for (const MjcfJoint& j : model.joints()) {
    if (j.type == MjcfJointType::Free) {
      if (j.qpos_adr == root_qpos) root_dof = j.dof_adr;
      continue;
    }
    if (j.type == MjcfJointType::Ball) {
      ball_dof.push_back(j.dof_adr);
      ball_qpos.push_back(j.qpos_adr);
      for (int k = 0; k < 3; ++k) dof_is_joint[j.dof_adr + k] = 1;
      continue;
    }
    dof_qpos[j.dof_adr] = j.qpos_adr;
    dof_is_joint[j.dof_adr] = 1;
    if (j.limited) {
      dof_lower[j.dof_adr] = j.lower;
      dof_upper[j.dof_adr] = j.upper;
      limited_qpos.push_back(j.qpos_adr);
      limited_lo.push_back(j.lower);
      limited_hi.push_back(j.upper);
    }
  }
  body_chain.resize(m->nbody);
  for (int b = 0; b < m->nbody; ++b) body_chain[b] = dof_chain(m, b);
  root_cols = body_chain[root_mjbody];
  merged.resize(nv);
  const int P = static_cast<int>(cfg.points.size());
  for (const IkPointTask& k : cfg.points) {
    point_ref.push_back(ref_of(k.target_body));
    anchor_ref.push_back(k.frame == IkPointFrame::Anchor ? ref_of(k.target_anchor) : PointRef{});
    std::vector<int> cols = body_chain[point_ref.back().mjbody];
    if (k.frame == IkPointFrame::Anchor) {
      const int n = merge_chains(cols, body_chain[anchor_ref.back().mjbody], merged.data());
      cols.assign(merged.begin(), merged.begin() + n);
    }
    point_cols.push_back(cols);
  }
  for (const IkOrientationTask& o : cfg.orientations) orient_ref.push_back(ref_of(o.target_body));
  for (int f : target->character->foot_bodies()) {
    const int b = mc->mujoco_body(f);
    if (std::find(foot_mjbody.begin(), foot_mjbody.end(), b) == foot_mjbody.end()) foot_mjbody.push_back(b);
  }
  stance_mjbody.assign(P, -1);
  for (int i = 0; i < P; ++i)
    if (cfg.points[i].frame == IkPointFrame::Ground && !cfg.points[i].source_feet.empty())
      stance_mjbody[i] = point_ref[i].mjbody;
  if (foot_mjbody.empty())
    for (int b : stance_mjbody)
      if (b >= 0 && std::find(foot_mjbody.begin(), foot_mjbody.end(), b) == foot_mjbody.end()) foot_mjbody.push_back(b);

  auto ground_index = [&](int b) {
    const auto it = std::find(ground_body.begin(), ground_body.end(), b);
    if (it != ground_body.end()) return static_cast<int>(it - ground_body.begin());
    ground_body.push_back(b);
    return static_cast<int>(ground_body.size()) - 1;
  };
  stance_ground.assign(P, -1);
  for (int i = 0; i < P; ++i)
    if (stance_mjbody[i] >= 0) stance_ground[i] = ground_index(stance_mjbody[i]);
  for (int b : foot_mjbody) foot_ground.push_back(ground_index(b));
  ground_body_z.assign(ground_body.size(), kInf);

  H.assign(static_cast<size_t>(nv) * nv, 0);
  g.assign(nv, 0);
  dq.assign(nv, 0);
  lo.assign(nv, 0);
  hi.assign(nv, 0);
  qp_work.assign(static_cast<size_t>(nv) * nv + 4 * nv, 0);
  qp_state.assign(nv, 0);
  J.assign(6 * static_cast<size_t>(nv), 0);
  e.assign(6, 0);
  w.assign(6, 0);
  q_prev.assign(nq, 0);
  q_first.assign(nq, 0);
  contacts.reserve(1024);
}

void IkRetargeter::Impl::init_skeleton() {
  const Character& S = *source->character;
  const Character& T = *target->character;
  BodyFrames sr, tr;
  S.forward_kinematics(ik_reference_pose(*source), sr);
  T.forward_kinematics(ik_reference_pose(*target), tr);
  const Eigen::Quaterniond qs = (sr.rotation[0] * S.root_reference()).normalized();
  const Eigen::Quaterniond qt = (tr.rotation[0] * T.root_reference()).normalized();
  skel_source_body.assign(T.num_bodies(), -1);
  skel_map.assign(T.num_bodies(), Eigen::Quaterniond::Identity());
  for (int b = 0; b < T.num_bodies(); ++b) {
    const int sb = b == 0 ? 0 : S.body_index(T.body_names()[b]);
    skel_source_body[b] = sb;
    if (sb >= 0) skel_map[b] = (sr.rotation[sb].conjugate() * qs * qt.conjugate() * tr.rotation[b]).normalized();
  }
}

void IkRetargeter::Impl::build_tasks(const IkTargets& tg, int t, int ncontacts) {
  const mjModel* m = mc->model().raw();
  const mjData* d = data->raw();
  std::fill(H.begin(), H.end(), 0.0);
  std::fill(g.begin(), g.end(), 0.0);
  const int P = static_cast<int>(cfg.points.size()), O = static_cast<int>(cfg.orientations.size());
  auto zero_cols = [&](const int* cols, int n, int rows) {
    for (int r = 0; r < rows; ++r)
      for (int k = 0; k < n; ++k) J[r * nv + cols[k]] = 0;
  };
  // Root: position and orientation of the root body.
  {
    const IkRootTask& rt = cfg.root;
    const int n = static_cast<int>(root_cols.size());
    zero_cols(root_cols.data(), n, 6);
    const double* p = d->xpos + 3 * root_mjbody;
    add_point_jacobian(m, d, root_cols, p, 1.0, J.data(), J.data() + 3 * nv);
    const Eigen::Vector3d ep = tg.root_position[t] - Eigen::Vector3d(p[0], p[1], p[2]);
    const Eigen::Matrix3d R = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(d->xmat + 9 * root_mjbody);
    const Eigen::Vector3d er = so3_log(Eigen::Matrix3d(tg.root_rotation[t].toRotationMatrix() * R.transpose()));
    for (int k = 0; k < 3; ++k) e[k] = ep[k], e[3 + k] = er[k];
    w[0] = w[1] = w[2] = rt.position_weight;
    w[3] = w[4] = rt.tilt_weight;
    w[5] = rt.heading_weight;
    accumulate_rows(nv, root_cols.data(), n, J.data(), 6, e.data(), w.data(), H.data(), g.data());
  }
  // Point tasks.
  for (int i = 0; i < P; ++i) {
    const IkPointTask& k = cfg.points[i];
    const std::vector<int>& cols = point_cols[i];
    const int n = static_cast<int>(cols.size());
    zero_cols(cols.data(), n, 6);
    const Eigen::Vector3d p = point_position(point_ref[i]);
    add_point_jacobian(m, d, body_chain[point_ref[i].mjbody], p.data(), 1.0, J.data(), J.data() + 3 * nv);
    Eigen::Vector3d cur = p;
    if (k.frame == IkPointFrame::Anchor) {
      const Eigen::Vector3d pa = point_position(anchor_ref[i]);
      add_point_jacobian(m, d, body_chain[anchor_ref[i].mjbody], pa.data(), -1.0, J.data(), nullptr);
      cur -= pa;
    }
    const size_t ti = static_cast<size_t>(t) * P + i;
    const Eigen::Vector3d ep = tg.point[ti] - cur;
    int rows = 3;
    for (int r = 0; r < 3; ++r) e[r] = ep[r], w[r] = k.position_weight;
    if (k.orientation_weight > 0) {
      const Eigen::Vector3d er =
          so3_log(Eigen::Matrix3d(tg.point_rotation[ti].toRotationMatrix() * point_rotation(point_ref[i]).transpose()));
      const double ow = k.frame == IkPointFrame::Ground && !tg.stance[ti]
                            ? k.orientation_weight * cfg.options.swing_orientation_factor  // a swinging foot
                            : k.orientation_weight;
      for (int r = 0; r < 3; ++r) e[3 + r] = er[r], w[3 + r] = ow;
      rows = 6;
    }
    accumulate_rows(nv, cols.data(), n, J.data(), rows, e.data(), w.data(), H.data(), g.data());
  }
  // Orientation tasks: rows 3..5 of the scratch hold jacr.
  for (int i = 0; i < O; ++i) {
    const std::vector<int>& cols = body_chain[orient_ref[i].mjbody];
    const int n = static_cast<int>(cols.size());
    zero_cols(cols.data(), n, 3);
    const Eigen::Vector3d p = point_position(orient_ref[i]);
    add_point_jacobian(m, d, cols, p.data(), 1.0, nullptr, J.data());
    const Eigen::Vector3d er = so3_log(Eigen::Matrix3d(tg.orientation[static_cast<size_t>(t) * O + i].toRotationMatrix() *
                                                       point_rotation(orient_ref[i]).transpose()));
    for (int r = 0; r < 3; ++r) e[r] = er[r], w[r] = cfg.orientations[i].weight;
    accumulate_rows(nv, cols.data(), n, J.data(), 3, e.data(), w.data(), H.data(), g.data());
  }
  // Ground: a foot whose lowest point is below z = 0 is pushed up (z row at that point).
  if (cfg.options.ground && cfg.options.ground_weight > 0) {
    for (int b : foot_mjbody) {
      const double zb = mjcf_lowest_z(mc->model(), *data, b);
      const double z = zb - ground_level;
      if (!(z < 0)) continue;
      const std::vector<int>& cols = body_chain[b];
      const int n = static_cast<int>(cols.size());
      zero_cols(cols.data(), n, 3);
      const double p[3] = {d->xpos[3 * b], d->xpos[3 * b + 1], zb};
      add_point_jacobian(m, d, cols, p, 1.0, J.data(), nullptr);
      e[0] = e[1] = 0, e[2] = -z;
      w[0] = w[1] = 0, w[2] = cfg.options.ground_weight;
      accumulate_rows(nv, cols.data(), n, J.data(), 3, e.data(), w.data(), H.data(), g.data());
    }
  }
  // Self-collision: n^T (v(p2) - v(p1)) = margin - distance for each penetrating contact
  // (normal from geom 1 to geom 2), one row.
  for (int c = 0; c < ncontacts; ++c) {
    const MjcfContact& k = contacts[c];
    if (!(k.distance < cfg.options.collision_margin)) continue;
    const int n = merge_chains(body_chain[k.body1], body_chain[k.body2], merged.data());
    zero_cols(merged.data(), n, 3);
    const double p[3] = {k.position.x(), k.position.y(), k.position.z()};
    add_point_jacobian(m, d, body_chain[k.body2], p, 1.0, J.data(), nullptr);
    add_point_jacobian(m, d, body_chain[k.body1], p, -1.0, J.data(), nullptr);
    // Row 0 = n^T (J2 - J1), in place over the three rows.
    for (int a = 0; a < n; ++a) {
      const int col = merged[a];
      J[col] = k.normal.x() * J[col] + k.normal.y() * J[nv + col] + k.normal.z() * J[2 * nv + col];
    }
    e[0] = cfg.options.collision_margin - k.distance;
    w[0] = cfg.options.collision_weight;
    accumulate_rows(nv, merged.data(), n, J.data(), 1, e.data(), w.data(), H.data(), g.data());
  }
  (void)t;
}

double IkRetargeter::Impl::step(const IkTargets& tg, int t, bool velocity_box, double dt, int ncontacts) {
  const IkOptions& o = cfg.options;
  double* q = data->qpos();
  mjcf_frames(mc->model(), *data);
  build_tasks(tg, t, ncontacts);
  // Regularisation: lambda on every dof; posture and smoothness on joint dofs:
  // H_ii += w, g_i += w (q_ref - q)_i.
  const bool smooth = velocity_box && o.smoothness_weight > 0;
  for (int i = 0; i < nv; ++i) {
    H[static_cast<size_t>(i) * nv + i] += o.damping;
    if (!dof_is_joint[i]) continue;
    H[static_cast<size_t>(i) * nv + i] += o.posture_weight + (smooth ? o.smoothness_weight : 0.0);
    const int qa = dof_qpos[i];
    if (qa >= 0) {
      g[i] += o.posture_weight * (cfg.rest_qpos[qa] - q[qa]);
      if (smooth) g[i] += o.smoothness_weight * (q_prev[qa] - q[qa]);
    }
  }
  for (size_t b = 0; b < ball_dof.size(); ++b) {  // omega = log(q^-1 q_ref) in the joint's frame
    const int qa = ball_qpos[b], da = ball_dof[b];
    const Eigen::Quaterniond cur(q[qa], q[qa + 1], q[qa + 2], q[qa + 3]);
    const double* r = cfg.rest_qpos.data() + qa;
    const Eigen::Vector3d wr = so3_log(cur.conjugate() * Eigen::Quaterniond(r[0], r[1], r[2], r[3]));
    const Eigen::Vector3d wp = so3_log(cur.conjugate() * Eigen::Quaterniond(q_prev[qa], q_prev[qa + 1], q_prev[qa + 2], q_prev[qa + 3]));
    for (int k = 0; k < 3; ++k) g[da + k] += o.posture_weight * wr[k] + (smooth ? o.smoothness_weight * wp[k] : 0.0);
  }
  // Box: joint limits, and the velocity limit around the previous frame.
  const double vstep = velocity_box && o.velocity_limit > 0 ? o.velocity_limit * dt : kInf;
  for (int i = 0; i < nv; ++i) {
    const int qa = dof_qpos[i];
    if (qa < 0) {
      lo[i] = -kInf, hi[i] = kInf;
      continue;
    }
    double l = dof_lower[i] - q[qa], h = dof_upper[i] - q[qa];
    if (vstep < kInf) {
      l = std::max(l, q_prev[qa] - vstep - q[qa]);
      h = std::min(h, q_prev[qa] + vstep - q[qa]);
    }
    lo[i] = std::min(l, 0.0);
    hi[i] = std::max(h, 0.0);
  }
  const int solves = ik_box_qp(nv, H.data(), g.data(), lo.data(), hi.data(), dq.data(), qp_work.data(), qp_state.data());
  double amax = 0;
  for (int i = 0; i < nv; ++i) {
    if (!std::isfinite(dq[i])) return -1;
    amax = std::max(amax, std::fabs(dq[i]));
  }
  if (solves < 0) return -1;
  mjcf_integrate(mc->model(), q, dq.data(), 1.0);
  mjcf_clamp_to_limits(mc->model(), q);
  return amax;
}

IkResult IkRetargeter::Impl::retarget(const Motion& motion) {
  const auto wall0 = std::chrono::steady_clock::now();
  const double cpu0 = thread_cpu_seconds();
  if (motion.frames.empty()) throw std::invalid_argument("IkRetargeter::retarget: the source motion has no frames");
  if (!(motion.fps > 0))
    throw std::invalid_argument("IkRetargeter::retarget: fps must be positive, found " + std::to_string(motion.fps));
  for (size_t t = 0; t < motion.frames.size(); ++t)
    if (static_cast<int>(motion.frames[t].joint_values.size()) != source->character->num_joint_values())
      throw std::invalid_argument("IkRetargeter::retarget: frame " + std::to_string(t) + " has " +
                                  std::to_string(motion.frames[t].joint_values.size()) + " joint values, source '" +
                                  source->character->name() + "' expects " +
                                  std::to_string(source->character->num_joint_values()));
  IkResult res;
  if (sk_target) {
    IkConfig c = cfg;
    c.options.source_ground_from_clip = false;  // plain scaling about the origin (see retarget_skeleton)
    const IkTargets tg = make_ik_targets(*source->character, c, motion);
    std::vector<Eigen::Vector3d> tracked;
    res = retarget_skeleton(motion, tg, tracked);
    res.report.jitter_ratio = jitter_ratio(cfg, tracked, tg.point, tg.frames);
  } else {
    const IkTargets tg = make_ik_targets(*source->character, cfg, motion);
    const int T = tg.frames, P = static_cast<int>(cfg.points.size());
    const IkOptions& o = cfg.options;
    const MjcfModel& model = mc->model();
    IkReport& rep = res.report;
    rep.frames = T;
    res.nq = nq;
    res.qpos.assign(static_cast<size_t>(T) * nq, 0.0);
    int num_primary = 0;
    for (const auto& k : cfg.points) num_primary += k.primary;
    rep.ee_errors.reserve(static_cast<size_t>(T) * num_primary);
    std::vector<Eigen::Vector3d> tracked(static_cast<size_t>(T) * P);  // [T, P] output point (relative for Anchor)
    const double dt = 1.0 / tg.fps;
    double* q = data->qpos();
    double carried_shift = 0;
    rep.min_lowest_z = kInf;
    for (int t = 0; t < T; ++t) {
      // Warm start: the previous frame moved by the root target's change (first frame: the rest
      // posture at the root target).
      if (t == 0) {
        std::copy(cfg.rest_qpos.begin(), cfg.rest_qpos.end(), q);
      } else {
        std::copy(q_prev.begin(), q_prev.end(), q);
      }
      if (root_qpos >= 0) {
        Eigen::Quaterniond r(q[root_qpos + 3], q[root_qpos + 4], q[root_qpos + 5], q[root_qpos + 6]);
        Eigen::Vector3d p(q[root_qpos], q[root_qpos + 1], q[root_qpos + 2]);
        if (t == 0) {
          p = tg.root_position[0];
          r = tg.root_rotation[0];
        } else {
          p += tg.root_position[t] - tg.root_position[t - 1];
          r = (tg.root_rotation[t] * tg.root_rotation[t - 1].conjugate() * r).normalized();
        }
        for (int k = 0; k < 3; ++k) q[root_qpos + k] = p[k];
        q[root_qpos + 3] = r.w(), q[root_qpos + 4] = r.x(), q[root_qpos + 5] = r.y(), q[root_qpos + 6] = r.z();
      }
      const bool first = t == 0;
      const int iters = first ? o.first_frame_iterations : o.iterations;
      for (int it = 0; it < iters; ++it) {
        const double amax = step(tg, t, !first, dt, 0);
        if (amax < 0) {
          ++rep.nonfinite_steps;
          break;
        }
        if (amax < o.step_tolerance) break;
      }
      // Self-collision: detect, push apart, re-detect.
      mjcf_frames(model, *data);
      int nc = mjcf_self_contacts(model, *data, contacts);
      auto penetrating = [&](int n) {
        double deepest = 0;
        for (int c = 0; c < n; ++c) deepest = std::min(deepest, contacts[c].distance);
        return deepest;
      };
      double deepest = penetrating(nc);
      if (deepest < 0) ++rep.frames_with_penetration_before;
      if (o.self_collision) {
        // A round is kept only if it does not deepen the deepest penetration (linearised
        // normals of mesh contacts can push one pair into another); else q is restored.
        for (int round = 0; round < o.collision_rounds && deepest < 0; ++round) {
          std::copy(q, q + nq, q_first.begin());
          if (step(tg, t, !first, dt, nc) < 0) {
            ++rep.nonfinite_steps;
            std::copy(q_first.begin(), q_first.end(), q);
            mjcf_frames(model, *data);
            nc = mjcf_self_contacts(model, *data, contacts);
            break;
          }
          mjcf_frames(model, *data);
          nc = mjcf_self_contacts(model, *data, contacts);
          const double after = penetrating(nc);
          if (after < deepest) {
            std::copy(q_first.begin(), q_first.end(), q);
            mjcf_frames(model, *data);
            nc = mjcf_self_contacts(model, *data, contacts);
            break;
          }
          deepest = after;
        }
      }
      if (deepest < 0) {
        ++rep.frames_with_penetration;
        rep.max_penetration = std::max(rep.max_penetration, -deepest);
      }
      // Ground rule: a stance foot touches z = 0 and nothing is below it.
      auto measure_ground_bodies = [&] {
        for (size_t g = 0; g < ground_body.size(); ++g) ground_body_z[g] = mjcf_lowest_z(model, *data, ground_body[g]);
      };
      auto lowest_stance_foot = [&] {
        double z = kInf;
        for (int i = 0; i < P; ++i)
          if (stance_ground[i] >= 0 && tg.stance[static_cast<size_t>(t) * P + i]) z = std::min(z, ground_body_z[stance_ground[i]]);
        return z;
      };
      // The height that the ground rule puts on z = 0 on a stance frame: the lowest stance foot,
      // or (ground_from_lowest_foot) the lowest foot, which is lower when a foot lands before its
      // source foot's stance flag rises or a stance foot lifts before its flag falls.
      auto lowest_stance = [&] {
        measure_ground_bodies();
        double z = lowest_stance_foot();
        if (o.ground_from_lowest_foot && std::isfinite(z))
          for (int g : foot_ground) z = std::min(z, ground_body_z[g]);
        return z;
      };
      double z_all = mjcf_lowest_z(model, *data, root_mjbody);
      double z_stance = lowest_stance();
      const bool stance = std::isfinite(z_stance);
      // Stance rounds: a geom below the ground height would make the final shift leave the stance
      // foot floating, so it is pushed up to that height first (a few steps). With
      // ground_from_lowest_foot no foot is below it, and the rounds only lift other geoms (a
      // knee); without it they also lifted a landing foot that had reached the ground before
      // its stance flag rose, with 1-3 extra steps on just those frames: on Spot, whose diagonal
      // pairs hand over the ground every step, the main source of its jerk (issue #22).
      if (o.ground && stance) {
        for (int round = 0; round < o.collision_rounds && z_all < z_stance - 0.25 * kStanceTolerance; ++round) {
          ground_level = z_stance;
          const double amax = step(tg, t, !first, dt, 0);
          ground_level = 0;
          if (amax < 0) {
            ++rep.nonfinite_steps;
            break;
          }
          mjcf_frames(model, *data);
          z_all = mjcf_lowest_z(model, *data, root_mjbody);
          z_stance = lowest_stance();
        }
      }
      double applied_shift = 0;
      if (o.ground && root_qpos >= 0 && std::isfinite(z_all)) {
        double shift;
        if (stance) {
          shift = -z_stance;
          if (z_all + shift < 0) shift = -z_all;
          carried_shift = shift;
        } else {
          carried_shift *= o.flight_shift_decay;
          shift = std::max(-z_all, carried_shift);
        }
        q[root_qpos + 2] += shift;
        applied_shift = shift;
        z_all += shift;
        if (stance) z_stance += shift;
        mjcf_frames(model, *data);
      }
      if (stance) {
        ++rep.stance_frames;
        rep.max_stance_gap = std::max(rep.max_stance_gap, lowest_stance_foot() + applied_shift);  // heights before the shift
      }
      if (std::isfinite(z_all)) rep.min_lowest_z = std::min(rep.min_lowest_z, z_all);
      // Metrics.
      for (int i = 0; i < P; ++i) {
        const IkPointTask& k = cfg.points[i];
        Eigen::Vector3d cur = point_position(point_ref[i]);
        if (k.frame == IkPointFrame::Anchor) cur -= point_position(anchor_ref[i]);
        tracked[static_cast<size_t>(t) * P + i] = cur;
        if (k.primary) rep.ee_errors.push_back((cur - tg.point[static_cast<size_t>(t) * P + i]).norm());
      }
      for (size_t j = 0; j < limited_qpos.size(); ++j) {
        const double v = q[limited_qpos[j]];
        if (v < limited_lo[j] - 1e-9 || v > limited_hi[j] + 1e-9) ++rep.limit_violations;
        if (v < limited_lo[j] + 1e-6 || v > limited_hi[j] - 1e-6) ++rep.limit_hits;
      }
      rep.joint_frames += static_cast<int64_t>(limited_qpos.size());
      std::copy(q, q + nq, q_prev.begin());
      std::copy(q, q + nq, res.qpos.begin() + static_cast<size_t>(t) * nq);
    }
    if (!std::isfinite(rep.min_lowest_z)) rep.min_lowest_z = 0;
    rep.jitter_ratio = jitter_ratio(cfg, tracked, tg.point, T);
    res.motion.fps = tg.fps;
    res.motion.frames.resize(T);
    for (int t = 0; t < T; ++t) res.motion.frames[t] = mc->qpos_to_pose(res.qpos.data() + static_cast<size_t>(t) * nq);
  }
  IkReport& rep = res.report;
  std::vector<double> sorted = rep.ee_errors;
  std::sort(sorted.begin(), sorted.end());
  double sum = 0;
  for (double v : sorted) sum += v;
  rep.ee_error_mean = sorted.empty() ? 0 : sum / sorted.size();
  rep.ee_error_p95 = quantile_sorted(sorted, 0.95);
  rep.ee_error_max = sorted.empty() ? 0 : sorted.back();
  rep.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
  rep.cpu_seconds = thread_cpu_seconds() - cpu0;
  if (rep.cpu_seconds <= 0) rep.cpu_seconds = 0;
  return res;
}

// Skeleton target: world rotations R_tgt[b] = R_src[b'](t) M_b for the body b' of the same name
// (bodies without one keep their rest local rotation), root R_tgt[0] = R_src[0] M_0, root
// position p_tgt = s p_src (s = the root scale, about the world origin). Same skeleton (human ->
// half-human): M = identity, so the joint rotations are copied and the root translation scaled.
IkResult IkRetargeter::Impl::retarget_skeleton(const Motion& motion, const IkTargets& tg,
                                               std::vector<Eigen::Vector3d>& tracked) {
  const Character& S = *source->character;
  const Character& T = *target->character;
  const int frames = static_cast<int>(motion.frames.size());
  const int nb = T.num_bodies();
  IkResult res;
  res.motion.fps = motion.fps;
  res.motion.frames.resize(frames);
  BodyFrames sf, tf;
  std::vector<Eigen::Quaterniond> world(nb);
  const Pose rest = T.rest_pose();
  const int P = static_cast<int>(cfg.points.size());
  IkReport& rep = res.report;
  rep.frames = frames;
  tracked.assign(static_cast<size_t>(frames) * P, Eigen::Vector3d::Zero());
  for (int t = 0; t < frames; ++t) {
    S.forward_kinematics(motion.frames[t], sf);
    Pose& out = res.motion.frames[t];
    out = rest;
    for (int b = 0; b < nb; ++b) {
      const int sb = skel_source_body[b];
      const int parent = T.body_parent()[b];
      if (sb >= 0) {
        world[b] = (sf.rotation[sb] * skel_map[b]).normalized();
      } else {
        const double* r = rest.joint_values.data() + 4 * (b - 1);
        world[b] = (world[parent] * Eigen::Quaterniond(r[0], r[1], r[2], r[3])).normalized();
      }
      if (b == 0) {
        out.root_rotation = world[0];
        continue;
      }
      Eigen::Quaterniond local = (world[parent].conjugate() * world[b]).normalized();
      // Keep the sign of the source's local quaternion (w >= 0 is not guaranteed upstream).
      double* v = out.joint_values.data() + 4 * (b - 1);
      const int sj = sb > 0 ? 4 * (sb - 1) : -1;
      if (sj >= 0) {
        const double* s = motion.frames[t].joint_values.data() + sj;
        if (s[0] * local.w() + s[1] * local.x() + s[2] * local.y() + s[3] * local.z() < 0) local.coeffs() *= -1;
      } else if (local.w() < 0) {
        local.coeffs() *= -1;
      }
      v[0] = local.w(), v[1] = local.x(), v[2] = local.y(), v[3] = local.z();
    }
    out.root_position = cfg.root.scale * sf.position[0];
    // End-effector error against the same targets the MJCF solver would track.
    T.forward_kinematics(out, tf);
    for (int i = 0; i < P; ++i) {
      const IkPointTask& k = cfg.points[i];
      Eigen::Vector3d cur = tf.position[k.target_body];
      if (k.frame == IkPointFrame::Anchor) cur -= tf.position[k.target_anchor];
      tracked[static_cast<size_t>(t) * P + i] = cur;
      if (k.primary) rep.ee_errors.push_back((cur - tg.point[static_cast<size_t>(t) * P + i]).norm());
    }
  }
  return res;
}

// ------------------------------------------------------------------------------------------------

IkRetargeter::IkRetargeter(const LoadedCharacter& source, const LoadedCharacter& target)
    : IkRetargeter(source, target, make_ik_config(source, target)) {}

IkRetargeter::IkRetargeter(const LoadedCharacter& source, const LoadedCharacter& target, IkConfig config)
    : impl_(std::make_unique<Impl>()) {
  if (!source.character || !target.character) throw std::invalid_argument("IkRetargeter: character not loaded");
  impl_->source = &source;
  impl_->target = &target;
  impl_->cfg = std::move(config);
  impl_->init();
  if (impl_->mc && static_cast<int>(impl_->cfg.rest_qpos.size()) != impl_->nq)
    throw std::invalid_argument("IkRetargeter: config.rest_qpos has " + std::to_string(impl_->cfg.rest_qpos.size()) +
                                " entries, the target model has nq = " + std::to_string(impl_->nq));
}
IkRetargeter::~IkRetargeter() = default;
IkRetargeter::IkRetargeter(IkRetargeter&&) noexcept = default;
IkRetargeter& IkRetargeter::operator=(IkRetargeter&&) noexcept = default;

IkResult IkRetargeter::retarget(const Motion& source_motion) { return impl_->retarget(source_motion); }
const IkConfig& IkRetargeter::config() const { return impl_->cfg; }
bool IkRetargeter::target_is_mjcf() const { return impl_->mc != nullptr; }

IkResult retarget_motion(const LoadedCharacter& source, const LoadedCharacter& target, const Motion& source_motion) {
  IkRetargeter r(source, target);
  return r.retarget(source_motion);
}

}  // namespace mf::kin
