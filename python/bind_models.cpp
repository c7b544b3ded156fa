// The trained models in the Python module: Tokenizer (a train-vq run: encode a motion to codes,
// decode codes to a motion), Retargeter (a train-flow run, or an exported .mfm through the C
// inference library: retarget a clip or one window, variations, reverse, chains) and ModelFile
// (an .mfm's feature-frame API as the C library offers it). The engine's calls run with the GIL
// released.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <stdexcept>

#include "flow/retarget.h"
#include "flow/retarget_chain.h"
#include "infer/moreflow.h"
#include "infer/fast_sampler.h"
#include "kinematics/character/conditions.h"
#include "kinematics/character/motion_features.h"
#include "kinematics/dataset/resample.h"
#include "python/bindings.h"
#include "vq/load_tokenizer.h"
#include "vq/motion_io.h"

namespace mf::py_module {

namespace {

// --- Tokenizer ---

struct PyTokenizer {
  std::shared_ptr<vq::LoadedTokenizer> tok;
  std::shared_ptr<const kin::LoadedCharacter> lc;
  kin::FeatureStats stats;
};

PyTokenizer load_tokenizer(const std::string& run, const std::vector<std::string>& roots) {
  PyTokenizer t;
  t.tok = std::make_shared<vq::LoadedTokenizer>(vq::load_tokenizer(run));
  kin::SpecSearchPaths search;
  search.roots.assign(roots.begin(), roots.end());
  t.lc = std::make_shared<kin::LoadedCharacter>(vq::load_tokenizer_character(*t.tok, search));
  t.stats = vq::tokenizer_stats(*t.tok);
  return t;
}

void bind_tokenizer(py::module_& m) {
  py::class_<PyTokenizer>(m, "Tokenizer", "A trained motion tokenizer (a train-vq run directory or checkpoint).")
      .def(py::init(&load_tokenizer), py::arg("run"), py::arg("models_root") = std::vector<std::string>{})
      .def_property_readonly("character", [](const PyTokenizer& t) { return PyCharacter{t.lc}; })
      .def_property_readonly("fps", [](const PyTokenizer& t) { return vq::tokenizer_fps(*t.tok); })
      .def_property_readonly("step", [](const PyTokenizer& t) { return t.tok->step; }, "training steps of the checkpoint")
      .def_property_readonly("codebook_size", [](const PyTokenizer& t) { return t.tok->model->arch.nb_code; })
      .def_property_readonly("frames_per_token", [](const PyTokenizer& t) { return t.tok->model->arch.downsample_factor(); })
      .def("encode",
           [](const PyTokenizer& t, const py::object& motion) {
             const PyMotion mo = motion_argument(motion, t.lc, vq::tokenizer_fps(*t.tok), "Tokenizer.encode");
             IndexTensor codes;
             {
               py::gil_scoped_release release;
               codes = t.tok->model->encode(vq::tokenizer_input(*t.tok, t.stats, *t.lc, mo.motion, "Tokenizer.encode"));
             }
             return tensor_to_numpy(codes.reshape({codes.numel()}));
           },
           py::arg("motion"), "Codes [T // frames_per_token] int32 of a Motion (or motion file) of the character.")
      .def("decode",
           [](const PyTokenizer& t, const CArray<int32_t>& codes, const py::object& start) {
             if (codes.ndim() != 1) throw std::invalid_argument("Tokenizer.decode: codes must be 1-D");
             const int64_t L = codes.shape(0);
             for (int64_t i = 0; i < L; ++i)
               if (codes.data()[i] < 0 || codes.data()[i] >= t.tok->model->arch.nb_code)
                 throw std::invalid_argument("Tokenizer.decode: code " + std::to_string(codes.data()[i]) + " at " +
                                             std::to_string(i) + " is not in [0, " +
                                             std::to_string(t.tok->model->arch.nb_code) + ")");
             kin::TrajectoryStart s;
             if (!start.is_none()) s = kin::trajectory_start(*t.lc->character, start.cast<PyMotion>().motion);
             const IndexTensor c = IndexTensor::from({1, L}, codes.data());
             kin::Motion out;
             {
               py::gil_scoped_release release;
               const Tensor y = t.tok->model->decode(c);  // [1, D, T]
               const int64_t D = y.size(1), T = y.size(2);
               const Tensor rows = kin::denormalize_features(y.reshape({D, T}).transpose_last2().contiguous(), t.stats);
               out = kin::decode_motion(*t.lc->character, rows, vq::tokenizer_fps(*t.tok), s);
             }
             return PyMotion{std::move(out), t.lc};
           },
           py::arg("codes"), py::arg("start") = py::none(),
           "The Motion decoded from codes, its root trajectory starting where `start` (a Motion) starts.")
      .def("reconstruct",
           [](const PyTokenizer& t, const py::object& motion) {
             const PyMotion mo = motion_argument(motion, t.lc, vq::tokenizer_fps(*t.tok), "Tokenizer.reconstruct");
             vq::Reconstruction r;
             {
               py::gil_scoped_release release;
               r = vq::reconstruct_motion(*t.tok, t.stats, *t.lc, mo.motion, "Tokenizer.reconstruct");
             }
             return py::make_tuple(tensor_to_numpy(r.codes.reshape({r.codes.numel()})), PyMotion{std::move(r.motion), t.lc},
                                   r.mpjpe_mm);
           },
           py::arg("motion"), "(codes, decoded Motion, MPJPE in mm): `moreflow reconstruct`.");
}

// --- ModelFile: the C inference library ---

void check(mf_status st) {
  if (st != MF_OK) throw std::runtime_error(mf_last_error());
}

struct PyModelFile {
  std::shared_ptr<mf_retargeter> r;
  std::string path;
  mf_side side(bool reverse, bool input) const { return (reverse == input) ? MF_TARGET : MF_SOURCE; }
  int32_t dim(mf_side s) const {
    int32_t d = 0;
    check(mf_retargeter_feature_dim(r.get(), s, &d));
    return d;
  }
  std::string character(mf_side s) const {
    const char* n = nullptr;
    check(mf_retargeter_character(r.get(), s, &n));
    return n;
  }
  std::vector<std::string> channel_names(mf_side s) const {
    std::vector<std::string> names(size_t(dim(s)));
    for (int32_t c = 0; c < int32_t(names.size()); ++c) {
      const char* n = nullptr;
      check(mf_retargeter_channel_name(r.get(), s, c, &n));
      names[c] = n;
    }
    return names;
  }
  std::vector<std::string> conditions() const {
    int32_t n = 0;
    check(mf_retargeter_condition_count(r.get(), &n));
    std::vector<std::string> names;
    for (int32_t i = 0; i < n; ++i) {
      const char* c = nullptr;
      check(mf_retargeter_condition_name(r.get(), i, &c));
      names.push_back(c);
    }
    return names;
  }
  int32_t window() const {
    int32_t w = 0;
    check(mf_retargeter_window(r.get(), &w, nullptr));
    return w;
  }
  double fps() const {
    double f = 0;
    check(mf_retargeter_window(r.get(), nullptr, &f));
    return f;
  }
  // Feature frames [T, D_in] -> [T', D_out]: one window (T = W) or the stream (any T).
  py::array_t<float> retarget(const CArray<float>& frames, const std::string& condition, const py::object& phi_arg,
                              double guidance, int steps, bool reverse, int stride) const {
    const int32_t Din = dim(side(reverse, true)), Do = dim(side(reverse, false)), W = window();
    const int32_t T = int32_t(check_matrix(frames, Din, path + " input features"));
    std::vector<float> phi;
    if (!phi_arg.is_none()) phi = phi_arg.cast<std::vector<float>>();
    mf_retarget_options o = mf_retarget_options_default();
    o.condition = condition.c_str();
    o.phi = phi.empty() ? nullptr : phi.data();
    o.phi_dim = int32_t(phi.size());
    o.guidance = float(guidance);
    o.steps = steps;
    o.reverse = reverse ? 1 : 0;
    std::vector<float> out(size_t(int64_t(T + W) * Do));
    int32_t written = 0;
    {
      py::gil_scoped_release release;
      if (T == W) {
        check(mf_retarget_window(r.get(), &o, frames.data(), T, Din, out.data(), int64_t(out.size()), nullptr, nullptr));
        written = T;
      } else {
        mf_stream* s = nullptr;
        check(mf_stream_create(r.get(), &o, stride, &s));
        int32_t n = 0;
        mf_status st = mf_stream_push(s, frames.data(), T, Din, out.data(), T + W, &n);
        if (st == MF_OK) {
          written = n;
          st = mf_stream_flush(s, out.data() + int64_t(written) * Do, T + W - written, &n);
          written += n;
        }
        mf_stream_destroy(s);
        check(st);
      }
    }
    out.resize(size_t(written) * Do);
    return vector_to_numpy(std::move(out), {written, Do});
  }
};

PyModelFile open_model_file(const std::string& path, int threads, bool map) {
  mf_retargeter* r = nullptr;
  check(mf_retargeter_open(path.c_str(), threads, map ? MF_OPEN_MMAP : 0, &r));
  return {std::shared_ptr<mf_retargeter>(r, mf_retargeter_close), path};
}

mf_side parse_side(const std::string& s) {
  if (s == "source") return MF_SOURCE;
  if (s == "target") return MF_TARGET;
  throw std::invalid_argument("side must be 'source' or 'target', got '" + s + "'");
}

void bind_model_file(py::module_& m) {
  py::class_<PyModelFile>(m, "ModelFile",
                          "An exported retargeter (`moreflow export-model RUN --out model.mfm`) through the C inference "
                          "library: de-normalised feature frames in, feature frames out.")
      .def(py::init(&open_model_file), py::arg("path"), py::arg("threads") = 1, py::arg("mmap") = false)
      .def_readonly("path", &PyModelFile::path)
      .def("character", [](const PyModelFile& f, const std::string& s) { return f.character(parse_side(s)); }, py::arg("side"))
      .def("feature_names", [](const PyModelFile& f, const std::string& s) { return f.channel_names(parse_side(s)); },
           py::arg("side"))
      .def_property_readonly("window", &PyModelFile::window, "frames per window")
      .def_property_readonly("fps", &PyModelFile::fps)
      .def_property_readonly("has_reverse",
                             [](const PyModelFile& f) {
                               int32_t h = 0;
                               check(mf_retargeter_has_reverse(f.r.get(), &h));
                               return h != 0;
                             })
      .def_property_readonly("conditions", &PyModelFile::conditions)
      .def("condition_dim",
           [](const PyModelFile& f, const std::string& condition, bool reverse) {
             int32_t d = 0;
             check(mf_retargeter_condition_dim(f.r.get(), condition.c_str(), f.side(reverse, true), &d));
             return d;
           },
           py::arg("condition"), py::arg("reverse") = false)
      .def("retarget_frames", &PyModelFile::retarget, py::arg("features"), py::arg("condition") = "null",
           py::arg("phi") = py::none(), py::arg("guidance") = 1.0, py::arg("steps") = 16, py::arg("reverse") = false,
           py::arg("stride") = 0,
           "Input feature frames [T, D_in] float32 -> output frames: T = window through mf_retarget_window, any other "
           "T through the stream (windows every `stride` frames, 0: window / 2). `phi`: the condition's raw features "
           "(one vector for every window), None for the null condition.");
}

// --- Retargeter ---

struct PyRetargeter {
  std::shared_ptr<flow::FlowRun> run;   // a train-flow run, or null for a model file
  std::shared_ptr<PyModelFile> file;    // an .mfm, or null
  std::shared_ptr<const kin::LoadedCharacter> source, target;
  const std::shared_ptr<const kin::LoadedCharacter>& input(bool reverse) const { return reverse ? target : source; }
  const std::shared_ptr<const kin::LoadedCharacter>& output(bool reverse) const { return reverse ? source : target; }
  double fps() const { return run ? run->pair.fps : file->fps(); }
};

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

PyRetargeter load_retargeter(const std::string& path, const std::vector<std::string>& roots, int threads,
                             bool graph_sampler) {
  PyRetargeter r;
  kin::SpecSearchPaths search;
  search.roots.assign(roots.begin(), roots.end());
  if (ends_with(path, ".mfm")) {
    r.file = std::make_shared<PyModelFile>(open_model_file(path, threads, false));
    search = kin::search_paths_with_env(search.roots);
    r.source = std::make_shared<kin::LoadedCharacter>(kin::load_character_by_name(r.file->character(MF_SOURCE), search));
    r.target = std::make_shared<kin::LoadedCharacter>(kin::load_character_by_name(r.file->character(MF_TARGET), search));
    return r;
  }
  r.run = std::make_shared<flow::FlowRun>(flow::load_flow_run(path, search));
  if (!graph_sampler) infer::attach_fast_sampler(*r.run);  // as the CLI: flow/fast_sampler.h
  r.source = std::shared_ptr<const kin::LoadedCharacter>(r.run, &r.run->pair.source_lc);
  r.target = std::shared_ptr<const kin::LoadedCharacter>(r.run, &r.run->pair.target_lc);
  return r;
}

struct RetargetCall {
  std::string condition = "null";
  double guidance = 1.0;
  int steps = 16;
  bool reverse = false;
  uint64_t seed = 0;
  bool sample = false;
  int candidates = 1;
  std::string stitch = "tokens";
  int64_t stride = 0;
  flow::RetargetOptions options() const {
    flow::RetargetOptions o;
    o.condition = condition;
    o.guidance = guidance;
    o.steps = steps;
    o.reverse = reverse;
    o.seed = seed;
    o.sample = sample;
    o.candidates = candidates;
    o.stitching = flow::parse_stitching(stitch);
    o.stride = stride;
    return o;
  }
};

// An .mfm retargets the clip's feature frames through the stream; Phi (non-null conditions)
// is the input term's over the whole clip as one window.
PyMotion retarget_with_file(const PyRetargeter& r, const kin::Motion& in, const RetargetCall& c) {
  const auto& in_lc = r.input(c.reverse);
  const auto& out_lc = r.output(c.reverse);
  const Tensor f = kin::encode_motion(*in_lc->character, in, in_lc->contact);
  py::object phi = py::none();
  if (c.condition != "null") {
    const auto set = kin::build_condition_set(*r.source, *r.target, {c.condition});
    for (const kin::PairCondition& pc : set)
      if (pc.name == c.condition) {
        const kin::ConditionTerm& term = c.reverse ? pc.target : pc.source;
        phi = py::cast(kin::condition_window(*in_lc->character, in, term, 0, int(in.frames.size())));
      }
  }
  const CArray<float> frames = tensor_to_numpy(f);
  const py::array_t<float> out = r.file->retarget(frames, c.condition, phi, c.guidance, c.steps, c.reverse, int(c.stride));
  const Tensor rows = Tensor::from({out.shape(0), out.shape(1)}, out.data());
  return {kin::decode_motion(*out_lc->character, rows, in.fps, kin::trajectory_start(*in_lc->character, in)), out_lc};
}

// The input as a Motion of the input character at the model's frame rate (as `moreflow retarget` reads it).
kin::Motion retarget_input(const PyRetargeter& r, const py::object& motion, bool reverse) {
  const auto& lc = r.input(reverse);
  kin::Motion m = motion_argument(motion, lc, r.fps(), "Retargeter.retarget").motion;
  if (std::fabs(m.fps - r.fps()) > 1e-6 * r.fps()) m = kin::resample_motion(*lc->character, m, r.fps());
  return m;
}

// One retargeting of `in` (seed and sampling in c), through `via` when given.
PyMotion retarget_once(const PyRetargeter& r, const kin::Motion& in, const RetargetCall& c, const PyRetargeter* via) {
  if (r.file) {
    if (via) throw std::invalid_argument("Retargeter.retarget: via= needs train-flow runs, not " + r.file->path);
    return retarget_with_file(r, in, c);
  }
  std::vector<flow::RetargetHop> hops{{r.run.get(), c.reverse}};
  std::shared_ptr<const kin::LoadedCharacter> out_lc = r.output(c.reverse);
  if (via) {
    if (!via->run) throw std::invalid_argument("Retargeter.retarget: via= needs a train-flow run, not " + via->file->path);
    const bool rev = flow::hop_direction(*via->run, out_lc->character->name(), "via");
    hops.push_back({via->run.get(), rev});
    out_lc = via->output(rev);
  }
  const flow::RetargetOptions o = c.options();
  kin::Motion result;
  {
    py::gil_scoped_release release;
    result = flow::retarget_chain(hops, in, o);
  }
  return {std::move(result), out_lc};
}

RetargetCall call_args(const std::string& condition, double guidance, int steps, bool reverse, uint64_t seed, bool sample,
                       int candidates, const std::string& stitch, int64_t stride) {
  return {condition, guidance, steps, reverse, seed, sample, candidates, stitch, stride};
}

// One window of raw input features [W, D_in] -> (output features [W, D_out], input codes, output codes).
py::tuple retarget_window(const PyRetargeter& r, const CArray<float>& features, const RetargetCall& c) {
  const auto& in_lc = r.input(c.reverse);
  if (r.file) {
    if (c.condition != "null")
      throw std::invalid_argument("Retargeter.retarget_window: an .mfm needs its Phi; use ModelFile.retarget_frames(phi=...)");
    return py::make_tuple(r.file->retarget(features, c.condition, py::none(), c.guidance, c.steps, c.reverse, 0), py::none(),
                          py::none());
  }
  const flow::FlowPair& pair = r.run->pair;
  const int64_t D = kin::make_feature_layout(*in_lc->character).dim, W = pair.window;
  const Tensor f = numpy_to_tensor(features, D, "Retargeter.retarget_window features");
  if (f.size(0) != W)
    throw std::invalid_argument("Retargeter.retarget_window: " + std::to_string(f.size(0)) + " frames, the model's window is " +
                                std::to_string(W));
  const kin::FeatureStats& in_stats = c.reverse ? pair.target_stats : pair.source_stats;
  const kin::FeatureStats& out_stats = c.reverse ? pair.source_stats : pair.target_stats;
  flow::WindowResult res;
  Tensor out;
  {
    py::gil_scoped_release release;
    const Tensor x = kin::normalize_features(f, in_stats).transpose_last2().contiguous().reshape({1, D, W});
    res = flow::retarget_windows(*r.run, x, c.options());
    const int64_t Do = res.output.size(1);
    out = kin::denormalize_features(res.output.reshape({Do, W}).transpose_last2().contiguous(), out_stats);
  }
  auto codes = [](const IndexTensor& t) -> py::object {
    if (!t.defined()) return py::none();
    return tensor_to_numpy(t.reshape({t.numel()}));
  };
  return py::make_tuple(tensor_to_numpy(out), codes(res.input_codes), codes(res.output_codes));
}

#define MF_RETARGET_ARGS                                                                                          \
  py::arg("condition") = "null", py::arg("guidance") = 1.0, py::arg("steps") = 16, py::arg("reverse") = false, \
      py::arg("seed") = 0, py::arg("sample") = false, py::arg("candidates") = 1, py::arg("stitch") = "tokens",   \
      py::arg("stride") = 0

void bind_retargeter(py::module_& m) {
  py::class_<PyRetargeter>(m, "Retargeter",
                           "A trained codebook flow: a train-flow run directory (or checkpoint), or an exported .mfm "
                           "model file. models_root: folders the characters' files (capture skeletons, robot MJCF) are "
                           "found in, then $MOREFLOW_MODELS_ROOT; threads: an .mfm's (the C library's); graph_sampler: "
                           "a run's most-likely tokens on the autograd graph path instead of the graph-free engine "
                           "(as `moreflow retarget --graph-sampler`). One Retargeter per Python thread.")
      .def(py::init(&load_retargeter), py::arg("path"), py::arg("models_root") = std::vector<std::string>{},
           py::arg("threads") = 1, py::arg("graph_sampler") = false)
      .def_property_readonly("source", [](const PyRetargeter& r) { return PyCharacter{r.source}; })
      .def_property_readonly("target", [](const PyRetargeter& r) { return PyCharacter{r.target}; })
      .def_property_readonly("fps", &PyRetargeter::fps)
      .def_property_readonly("window", [](const PyRetargeter& r) { return r.run ? r.run->pair.window : int64_t(r.file->window()); })
      .def_property_readonly("path", [](const PyRetargeter& r) { return r.run ? r.run->path : r.file->path; },
                             "the checkpoint or model file read")
      .def_property_readonly("conditions",
                             [](const PyRetargeter& r) {
                               if (r.file) return r.file->conditions();
                               std::vector<std::string> n;
                               for (const auto& c : r.run->pair.conditions) n.push_back(c.name);
                               return n;
                             })
      .def(
          "retarget",
          [](const PyRetargeter& r, const py::object& motion, const std::string& condition, double guidance, int steps,
             bool reverse, uint64_t seed, bool sample, int candidates, const std::string& stitch, int64_t stride,
             const PyRetargeter* via) {
            const RetargetCall c = call_args(condition, guidance, steps, reverse, seed, sample, candidates, stitch, stride);
            return retarget_once(r, retarget_input(r, motion, reverse), c, via);
          },
          py::arg("motion"), MF_RETARGET_ARGS, py::arg("via") = nullptr,
          "Retargets a clip (a Motion of the input character, or a .bvh / qpos .csv path) as `moreflow retarget` does: "
          "condition name and guidance gamma (Eq. 10), Euler steps, reverse (target -> source), sample (draw jumps and "
          "tokens, seeded) or the most likely tokens, K candidates, window stitching ('tokens', 'tokens-one-pass', "
          "'crossfade'), stride (0: window / 2); via: a second Retargeter to chain the output through (its direction "
          "follows from the characters). Returns the output character's Motion.")
      .def(
          "variations",
          [](const PyRetargeter& r, const py::object& motion, int n, const std::string& condition, double guidance,
             int steps, bool reverse, uint64_t seed, int candidates, const std::string& stitch, int64_t stride,
             const PyRetargeter* via) {
            if (n < 1) throw std::invalid_argument("Retargeter.variations: n must be >= 1");
            const kin::Motion in = retarget_input(r, motion, reverse);
            py::list out;
            for (int i = 0; i < n; ++i) {
              const RetargetCall c =
                  call_args(condition, guidance, steps, reverse, seed + uint64_t(i), true, candidates, stitch, stride);
              out.append(retarget_once(r, in, c, via));
            }
            return out;
          },
          py::arg("motion"), py::arg("n"), py::arg("condition") = "null", py::arg("guidance") = 1.0, py::arg("steps") = 16,
          py::arg("reverse") = false, py::arg("seed") = 0, py::arg("candidates") = 1, py::arg("stitch") = "tokens",
          py::arg("stride") = 0, py::arg("via") = nullptr,
          "n sampled retargetings, seeds seed, seed + 1, ... (`moreflow retarget --samples n --seed seed`).")
      .def(
          "retarget_window",
          [](const PyRetargeter& r, const CArray<float>& features, const std::string& condition, double guidance, int steps,
             bool reverse, uint64_t seed, bool sample) {
            return retarget_window(r, features, call_args(condition, guidance, steps, reverse, seed, sample, 1, "tokens", 0));
          },
          py::arg("features"), py::arg("condition") = "null", py::arg("guidance") = 1.0, py::arg("steps") = 16,
          py::arg("reverse") = false, py::arg("seed") = 0, py::arg("sample") = false,
          "One window of the input character's raw features [window, D_in] (Character.encode_features) -> (output "
          "features [window, D_out], input codes, output codes); Phi of the condition is the window's own.");
}

}  // namespace

void bind_models(py::module_& m) {
  bind_tokenizer(m);
  bind_model_file(m);
  bind_retargeter(m);
}

}  // namespace mf::py_module
