// The graph-free token sampler (flow/fast_sampler.h, infer/fast_sampler.h) against the graph
// path it replaces: on a run with random weights (infer::random_flow_run, human ->
// small-humanoid, the tiny shapes of `export-model --random tiny`), retarget_tokens gives the same
// codes with and without the sampler attached for every condition, guidance 0 / 1 / 2, forward
// and reverse, with and without held tokens (token stitching), and retarget_motion's frames are
// then bit-identical (the decoder is shared). Requests the sampler does not compute (variations)
// still go to the graph. Also: the in-memory model file equals the bytes export-model writes.
#include <doctest/doctest.h>

#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <memory>
#include <string>
#include <vector>

#include "core/rng.h"
#include "flow/retarget.h"
#include "infer/fast_sampler.h"
#include "kinematics/synth/synth.h"

namespace {

using namespace mf;

flow::FlowRun tiny_run(uint64_t seed) {
  vq::VqArch v;
  v.nb_code = 64, v.code_dim = 16, v.width = 32, v.depth = 2;
  flow::FlowArch fa;
  fa.d_model = 32, fa.layers = 2, fa.heads = 4, fa.d_ff = 64;
  return infer::random_flow_run("human", "small-humanoid", v, v, fa, {"root-vel", "local-ee:both-arms"}, seed);
}

// Random normalised windows [N, D, W] of the direction's input character.
Tensor random_windows(const flow::FlowRun& run, bool reverse, int64_t N, uint64_t seed) {
  const int64_t D = (reverse ? run.pair.target_tok : run.pair.source_tok).model->arch.input_dim, W = run.pair.window;
  Tensor w = Tensor::empty({N, D, W});
  Rng rng(seed);
  for (int64_t i = 0; i < w.numel(); ++i) w.data()[i] = rng.uniform(-1.5f, 1.5f);
  return w;
}

std::vector<int32_t> codes_of(const IndexTensor& t) { return std::vector<int32_t>(t.data(), t.data() + t.numel()); }

// Forwards to the engine's sampler and counts the windows it was asked for: the comparisons
// below mean something only if the fast path was taken.
struct CountingSampler final : flow::FastTokenSampler {
  std::shared_ptr<flow::FastTokenSampler> inner;
  int64_t windows = 0;
  void sample(const flow::TokenSampleRequest& r, const int32_t* in, int32_t* out) override {
    ++windows;
    inner->sample(r, in, out);
  }
};

}  // namespace

TEST_CASE("fast sampler: the same codes as the graph sampler for every condition, guidance and direction") {
  flow::FlowRun run = tiny_run(3);
  REQUIRE_FALSE(run.fast);
  REQUIRE(infer::attach_fast_sampler(run));
  REQUIRE(run.fast);
  auto counting = std::make_shared<CountingSampler>();
  counting->inner = run.fast;
  const std::shared_ptr<flow::FastTokenSampler> sampler = counting;
  // the same run with the sampler detached (graph) and attached (fast)
  auto tokens = [&](bool fast, auto&&... args) {
    run.fast = fast ? sampler : nullptr;
    return flow::retarget_tokens(run, args...);
  };
  flow::FlowRun& graph = run;
  int64_t compared = 0;
  for (bool reverse : {false, true})
    for (const kin::PairCondition& pc : graph.pair.conditions)
      for (double g : {0.0, 1.0, 2.0}) {
        flow::RetargetOptions o;
        o.condition = pc.name;
        o.guidance = g;
        o.reverse = reverse;
        const Tensor windows = random_windows(graph, reverse, 6, 11 + compared);
        const flow::EncodedWindows e = flow::encode_windows(graph, windows, o);
        const IndexTensor want = tokens(false, e.codes, e.phi, o);
        const IndexTensor got = tokens(true, e.codes, e.phi, o);
        CAPTURE(pc.name);
        CAPTURE(g);
        CAPTURE(reverse);
        CHECK(codes_of(got) == codes_of(want));
        // token stitching: the first half held at random output tokens, sampling from the held share's step
        const int64_t L = e.codes.size(1), V = reverse ? graph.model->arch.source_vocab : graph.model->arch.target_vocab;
        IndexTensor held = IndexTensor::full({6, L}, -1);
        Rng rng(99 + compared);
        for (int64_t n = 0; n < 6; ++n)
          for (int64_t l = 0; l < L / 2; ++l) held.data()[n * L + l] = static_cast<int32_t>(rng.below(uint64_t(V)));
        const int first = flow::first_step_for_held(0.5, graph.kappa, o.steps);
        const IndexTensor want_h = tokens(false, e.codes, e.phi, o, &held, first);
        const IndexTensor got_h = tokens(true, e.codes, e.phi, o, &held, first);
        CHECK(codes_of(got_h) == codes_of(want_h));
        for (int64_t n = 0; n < 6; ++n)
          for (int64_t l = 0; l < L / 2; ++l) CHECK(got_h.data()[n * L + l] == held.data()[n * L + l]);
        ++compared;
      }
  CHECK(compared == 2 * int64_t(graph.pair.conditions.size()) * 3);
  CHECK(counting->windows == compared * 2 * 6);  // 6 windows, plain and held, per comparison
}

TEST_CASE("fast sampler: retarget_motion is bit-identical in every stitching mode and variations stay on the graph") {
  flow::FlowRun graph = tiny_run(8);
  REQUIRE(infer::attach_fast_sampler(graph));
  auto counting = std::make_shared<CountingSampler>();
  counting->inner = graph.fast;
  const std::shared_ptr<flow::FastTokenSampler> sampler = counting;
  auto motion = [&](bool fast, const kin::Motion& m, const flow::RetargetOptions& o) {
    graph.fast = fast ? sampler : nullptr;
    return flow::retarget_motion(graph, m, o);
  };
  const kin::Motion walk = kin::synthesize_motion(dynamic_cast<const kin::SkeletonCharacter&>(*graph.pair.source_lc.character),
                                                  kin::draw_synth_params(kin::SynthKind::Walk, kin::SynthWalking::Random, 4, 3.0, 30.0));
  REQUIRE(walk.frames.size() > 64);  // several windows
  for (flow::Stitching st : {flow::Stitching::tokens, flow::Stitching::tokens_one_pass, flow::Stitching::crossfade}) {
    flow::RetargetOptions o;
    o.condition = "root-vel";
    o.guidance = 2.0;
    o.stitching = st;
    const kin::Motion a = motion(false, walk, o), b = motion(true, walk, o);
    CAPTURE(flow::stitching_name(st));
    REQUIRE(a.frames.size() == b.frames.size());
    const std::vector<double> ra = graph.pair.target_lc.character->motion_to_rows(a, kin::MotionRows::File);
    const std::vector<double> rb = graph.pair.target_lc.character->motion_to_rows(b, kin::MotionRows::File);
    REQUIRE(ra.size() == rb.size());
    CHECK(std::memcmp(ra.data(), rb.data(), ra.size() * sizeof(double)) == 0);
  }
  // sampled variations go to the graph sampler (the engine draws nothing): same seed, same frames
  flow::RetargetOptions o;
  o.condition = "root-vel";
  o.sample = true;
  o.seed = 5;
  const Tensor windows = random_windows(graph, false, 4, 21);
  const flow::EncodedWindows e = flow::encode_windows(graph, windows, o);
  graph.fast = nullptr;
  const IndexTensor want = flow::retarget_tokens(graph, e.codes, e.phi, o);
  CHECK(counting->windows > 0);  // the stitched clips went through the fast sampler
  const int64_t before = counting->windows;
  graph.fast = sampler;
  CHECK(codes_of(flow::retarget_tokens(graph, e.codes, e.phi, o)) == codes_of(want));
  CHECK(counting->windows == before);  // variations never reach it
}

TEST_CASE("fast sampler: the in-memory model equals the exported file and bad requests are refused") {
  const flow::FlowRun run = tiny_run(2);
  const std::string path = (std::filesystem::temp_directory_path() / ("mf-fast-sampler-" + std::to_string(::getpid()) + ".mfm")).string();
  const nlohmann::json origin = {{"test", "fast sampler"}};
  infer::export_flow_run(run, path, true, origin);
  std::ifstream f(path, std::ios::binary);
  const std::vector<unsigned char> on_disk((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  std::filesystem::remove(path);
  CHECK(infer::flow_model_writer(run, true, origin).serialize() == on_disk);
  infer::Engine engine(std::make_unique<infer::ModelFile>(on_disk, "memory"), 1);
  CHECK(engine.tokens_per_window() == 8);
  std::vector<int32_t> in(8, 3), out(8, -1);
  infer::RetargetRequest req;
  engine.sample_tokens(req, in.data(), out.data());
  for (int32_t c : out) CHECK((c >= 0 && c < 64));
  req.condition = 7;
  CHECK_THROWS_WITH_AS(engine.sample_tokens(req, in.data(), out.data()), doctest::Contains("condition index 7"), infer::EngineError);
  req.condition = 1;  // root-vel needs its Phi
  CHECK_THROWS_WITH_AS(engine.sample_tokens(req, in.data(), out.data()), doctest::Contains("Phi values, got 0"), infer::EngineError);
  req.condition = 0;
  in[2] = 64;
  CHECK_THROWS_WITH_AS(engine.sample_tokens(req, in.data(), out.data()), doctest::Contains("input code 64 at position 2"),
                       infer::EngineError);
  // a corrupted byte fails the checksum, naming the stand-in path
  std::vector<unsigned char> bad = on_disk;
  bad[bad.size() - 5] ^= 0x40;
  CHECK_THROWS_WITH_AS(infer::ModelFile(bad, "in-memory copy"), doctest::Contains("in-memory copy: checksum mismatch"),
                       infer::ModelFileError);
}
