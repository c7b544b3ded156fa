// `moreflow retarget --model RUN --input FILE --condition NAME --guidance G --out FILE
//  [--reverse] [--via RUN] [--steps N] [--samples N --seed S] [--candidates K] [--stitch tokens|tokens-one-pass|crossfade]
//  [--stream] [--graph-sampler]`: retargets a clip with
// a trained codebook flow (flow/retarget.h) and writes BVH (skeleton targets) or qpos CSV
// (MJCF targets; OUT.npz: the qpos .npz of kinematics/character/qpos_npz.h; OUT.pkl or --layout
// gmr|beyondmimic: the layouts of kinematics/character/robot_layouts.h). --via RUN chains a second model (A -> B with --model, in the direction --reverse gives;
// B -> C with --via, whose direction follows from B). --samples N writes N variations (sampled jumps and
// tokens, seeds S, S+1, ...) to OUT_0.ext, OUT_1.ext, ... (OUT itself when N = 1).
// --stream reads input frames on stdin (skeleton inputs: one BVH MOTION row per line in the
// character's channel order; MJCF inputs: one qpos row per line, comma-separated, optionally
// preceded by a time column as in qpos CSV files; lines that do not start with a number skipped) and writes output
// frames the same way on stdout. With token stitching (the default; flow/retarget_stream.h) frames come out as
// they become final, at most W + 1 input frames behind per hop (--via adds a hop), continuous across windows;
// with --stitch crossfade
// (and for continuous-latent runs) each block of W frames is retargeted on its own, one window of latency.
// Most-likely token sampling runs on the graph-free engine (infer/fast_sampler.h) unless
// --graph-sampler; variations (--samples) and --candidates' proposals always sample on the graph.
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>

#include "cli/command_registry.h"
#include "cli/retarget_options.h"
#include "core/parallel.h"
#include "flow/retarget.h"
#include "flow/retarget_chain.h"
#include "flow/retarget_stream.h"
#include "flow/stream_input.h"
#include "infer/fast_sampler.h"
#include "vq/motion_io.h"

namespace {

using namespace mf;
using namespace mf::flow;

std::string variation_path(const std::string& out, int i, int n) {
  if (n <= 1) return out;
  std::filesystem::path p(out);
  return (p.parent_path() / (p.stem().string() + "_" + std::to_string(i) + p.extension().string())).string();
}

// Frames as rows of the character's motion file (MotionRows::File), one line each: BVH rows
// space-separated, qpos rows comma-separated (no time column).
void write_frames(const kin::LoadedCharacter& lc, const kin::Motion& m, std::ostream& out) {
  const kin::Character& c = *lc.character;
  const size_t width = c.motion_row_columns().size();
  const char* sep = c.motion_file_format() == kin::MotionFileFormat::Bvh ? " " : ",";
  const std::vector<double> rows = c.motion_to_rows(m, kin::MotionRows::File);
  for (size_t t = 0; t < m.frames.size(); ++t) {
    for (size_t k = 0; k < width; ++k) out << (k ? sep : "") << rows[t * width + k];
    out << "\n";
  }
  out.flush();
}

struct RetargetArgs {
  std::string model;
  std::string input;
  std::string out;
  std::string via;
  std::string condition = "null";
  std::string stitch = "tokens";
  std::string layout;  // --layout: robot output layout (kinematics/character/robot_layouts.h); "" by extension
  double guidance = 1.0;
  bool reverse = false;
  bool stream = false;
  bool graph_sampler = false;
  int steps = 16;
  int samples = 0;
  int threads = 0;
  int candidates = 1;
  uint64_t seed = 0;
};

void run_retarget(const RetargetArgs& a) {
  if (a.threads > 0) set_num_threads(a.threads);
  FlowRun first = load_flow_run(a.model);
  if (!a.graph_sampler) infer::attach_fast_sampler(first);  // flow/fast_sampler.h
  FlowRun second;
  std::vector<RetargetHop> hops{{&first, a.reverse}};
  const kin::LoadedCharacter& in_lc = input_character(first, a.reverse);
  if (!a.via.empty()) {
    second = load_flow_run(a.via);
    if (!a.graph_sampler) infer::attach_fast_sampler(second);
    const std::string mid = output_character(first, a.reverse).character->name();
    hops.push_back({&second, hop_direction(second, mid, "--via")});
  }
  const kin::LoadedCharacter& out_lc = output_character(*hops.back().run, hops.back().reverse);
  RetargetOptions o;
  o.condition = a.condition;
  o.guidance = a.guidance;
  o.steps = a.steps;
  o.seed = a.seed;
  o.sample = a.samples > 0;
  o.candidates = a.candidates;
  o.stitching = parse_stitching(a.stitch);
  bool token_stream = o.stitching != Stitching::crossfade;
  for (const RetargetHop& h : hops) token_stream = token_stream && !h.run->is_continuous();
  if (a.stream && token_stream) {
    std::vector<StreamRetargeter> chain;
    for (const RetargetHop& h : hops) {
      RetargetOptions ho = o;
      ho.reverse = h.reverse;
      chain.emplace_back(*h.run, ho);
    }
    // frames through every hop in turn; `tail` = true: end of input
    auto pass = [&](kin::Motion m, bool tail) {
      for (StreamRetargeter& s : chain) {
        kin::Motion next;
        next.fps = m.fps;
        for (const kin::Pose& p : m.frames) {
          kin::Motion got = s.push(p);
          next.frames.insert(next.frames.end(), got.frames.begin(), got.frames.end());
        }
        if (tail) {
          kin::Motion rest = s.finish();
          next.frames.insert(next.frames.end(), rest.frames.begin(), rest.frames.end());
        }
        m = std::move(next);
      }
      if (!m.frames.empty()) write_frames(out_lc, m, std::cout);
    };
    std::string line;
    int64_t lineno = 0;
    while (std::getline(std::cin, line)) {
      ++lineno;
      if (!is_stream_frame_line(line)) continue;
      kin::Motion one;
      one.fps = first.pair.fps;
      one.frames.push_back(parse_stream_frame_line(in_lc, line, lineno));
      pass(std::move(one), false);
    }
    kin::Motion none;
    none.fps = first.pair.fps;
    pass(std::move(none), true);
    return;
  }
  if (a.stream) {
    const int64_t W = first.pair.window;
    kin::Motion chunk;
    chunk.fps = first.pair.fps;
    std::string line;
    int64_t lineno = 0;
    auto flush = [&] {
      if (chunk.frames.empty()) return;
      write_frames(out_lc, retarget_chain(hops, chunk, o), std::cout);
      chunk.frames.clear();
    };
    while (std::getline(std::cin, line)) {
      ++lineno;
      if (!is_stream_frame_line(line)) continue;
      chunk.frames.push_back(parse_stream_frame_line(in_lc, line, lineno));
      if (int64_t(chunk.frames.size()) == W) flush();
    }
    flush();
    return;
  }
  if (a.input.empty() || a.out.empty()) throw std::runtime_error("--input and --out are required (unless --stream)");
  const kin::Motion motion = vq::read_character_motion(in_lc, a.input, first.pair.fps);
  const int n = std::max(1, a.samples);
  for (int i = 0; i < n; ++i) {
    o.seed = a.seed + static_cast<uint64_t>(i);
    const kin::Motion result = retarget_chain(hops, motion, o);
    const std::string path = variation_path(a.out, i, a.samples);
    vq::write_character_motion(out_lc, result, path, a.layout);
    std::fprintf(stderr, "retarget: %s -> %s: %zu frames -> %s\n", in_lc.character->name().c_str(),
                 out_lc.character->name().c_str(), result.frames.size(), path.c_str());
  }
}

void add_retarget(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<RetargetArgs>(
      app, "retarget", "Retarget a motion with a trained codebook flow", run_retarget);
  cmd->add_option("--model", a->model, "train-flow run directory")->required();
  cmd->add_option("--input", a->input, "input motion (.bvh or qpos .csv of the model's input character)");
  cmd->add_option("--condition", a->condition, "condition name (null: unconditional)")->default_val("null");
  cmd->add_option("--guidance", a->guidance, "guidance scale gamma (Eq. 10)")->default_val(1.0);
  cmd->add_option("--out", a->out, "output motion (.bvh for skeleton targets, qpos .csv or .npz for MJCF targets)");
  cmd->add_option("--layout", a->layout,
                  "robot output layout: moreflow (.npz, qpos .csv), gmr (.pkl, .npz) or beyondmimic (.csv for "
                  "csv_to_npz, .npz); default moreflow, gmr for .pkl (docs/kinematics.md \"Robot motion layouts\")");
  cmd->add_flag("--reverse", a->reverse, "run the model target -> source");
  cmd->add_option("--via", a->via, "a second train-flow run: chain the first model's output through it");
  cmd->add_option("--steps", a->steps, "Euler steps")->default_val(16);
  cmd->add_option("--samples", a->samples, "number of sampled variations (0: the most likely tokens)")->default_val(0);
  cmd->add_option("--seed", a->seed, "seed of the first variation")->default_val(0);
  cli::add_candidates_option(cmd, a->candidates,
                             "decode K token proposals per window and keep the one whose features are closest to the "
                             "condition (discrete runs; 1: the sampler's tokens alone; docs/results.md has the trade-off)");
  cli::add_stitch_option(cmd, a->stitch,
                         "how windows join: tokens (consecutive windows share their overlapping tokens; each window "
                         "decoded, frames blended), tokens-one-pass (the same tokens decoded in one pass) or crossfade "
                         "(windows retargeted independently, frames blended)")
      ->default_val("tokens");
  cmd->add_flag("--stream", a->stream, "frames on stdin -> frames on stdout as they become final (token stitching: at most W + 1 frames behind per hop)");
  cmd->add_option("--threads", a->threads, "OpenMP threads (0: the default)")->default_val(0);
  cmd->add_flag("--graph-sampler", a->graph_sampler,
                "sample tokens on the autograd graph path instead of the graph-free engine (flow/fast_sampler.h; for "
                "comparison: same codes up to float rounding, about twice as slow)");
}

}  // namespace

MF_REGISTER_COMMAND(add_retarget);
