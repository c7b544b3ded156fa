// `moreflow retarget --model RUN --input FILE --condition NAME --guidance G --out FILE
//  [--reverse] [--via RUN] [--steps N] [--samples N --seed S] [--candidates K] [--stitch tokens|tokens-one-pass|crossfade]
//  [--stream]`: retargets a clip with
// a trained codebook flow (flow/retarget.h) and writes BVH (skeleton targets) or qpos CSV
// (MJCF targets). --via RUN chains a second model (A -> B with --model, in the direction --reverse gives;
// B -> C with --via, whose direction follows from B). --samples N writes N variations (sampled jumps and
// tokens, seeds S, S+1, ...) to OUT_0.ext, OUT_1.ext, ... (OUT itself when N = 1).
// --stream reads input frames on stdin (skeleton inputs: one BVH MOTION row per line in the
// character's channel order; MJCF inputs: one qpos row per line, comma-separated, optionally
// preceded by a time column as in qpos CSV files; lines that do not start with a number skipped) and writes output
// frames the same way on stdout. With token stitching (the default; flow/retarget_stream.h) frames come out as
// they become final, at most W + 1 input frames behind per hop (--via adds a hop), continuous across windows;
// with --stitch crossfade
// (and for continuous-latent runs) each block of W frames is retargeted on its own, one window of latency.
#include <cstdio>
#include <filesystem>
#include <cctype>
#include <iostream>
#include <sstream>
#include <string>

#include "cli/command_registry.h"
#include "core/parallel.h"
#include "flow/retarget.h"
#include "flow/retarget_stream.h"
#include "kinematics/character/mjcf_character.h"
#include "kinematics/character/qpos_csv.h"
#include "kinematics/character/skeleton_character.h"
#include "vq/motion_io.h"

namespace {

using namespace mf;
using namespace mf::flow;

struct Hop {
  FlowRun* run;
  bool reverse;
};

// Direction of `run` that takes `character` as input; throws when neither does.
bool hop_direction(const FlowRun& run, const std::string& character, const std::string& what) {
  if (run.pair.source_lc.character->name() == character) return false;
  if (run.pair.target_lc.character->name() == character) return true;
  throw std::runtime_error(what + " (" + run.path + ") maps " + run.pair.source_lc.character->name() + " <-> " +
                           run.pair.target_lc.character->name() + ", not " + character);
}

std::string variation_path(const std::string& out, int i, int n) {
  if (n <= 1) return out;
  std::filesystem::path p(out);
  return (p.parent_path() / (p.stem().string() + "_" + std::to_string(i) + p.extension().string())).string();
}

// One input frame line -> a pose of `lc`'s character.
kin::Pose parse_frame(const kin::LoadedCharacter& lc, const std::string& line, int64_t lineno) {
  std::string s = line;
  for (char& ch : s)
    if (ch == ',') ch = ' ';
  std::istringstream is(s);
  std::vector<double> v;
  double x;
  while (is >> x) v.push_back(x);
  if (const auto* sc = dynamic_cast<const kin::SkeletonCharacter*>(lc.character.get())) {
    kin::Bvh b = sc->file_skeleton();  // rows as motion_to_bvh writes them (true size)
    if (int(v.size()) != b.num_channels)
      throw std::runtime_error("stdin line " + std::to_string(lineno) + ": " + std::to_string(v.size()) +
                               " values, expected " + std::to_string(b.num_channels) + " BVH channels");
    b.num_frames = 1;
    b.values = v;
    return sc->motion_from_bvh(b).frames.at(0);
  }
  if (const auto* mc = dynamic_cast<const kin::MjcfCharacter*>(lc.character.get())) {
    const int nq = static_cast<int>(kin::qpos_column_names(mc->model()).size());
    if (int(v.size()) == nq + 1) v.erase(v.begin());  // a qpos CSV row with its leading time column
    if (int(v.size()) != nq)
      throw std::runtime_error("stdin line " + std::to_string(lineno) + ": " + std::to_string(v.size()) +
                               " values, expected nq = " + std::to_string(nq) + " (or time + nq)");
    return mc->qpos_to_pose(v.data());
  }
  throw std::runtime_error("--stream: unsupported input character " + lc.character->name());
}

// Lines that do not start with a number (headers, comments, blank lines) are skipped.
bool is_frame_line(const std::string& line) {
  const size_t p = line.find_first_not_of(" \t");
  return p != std::string::npos && (std::isdigit(static_cast<unsigned char>(line[p])) || line[p] == '-' || line[p] == '.');
}

void write_frames(const kin::LoadedCharacter& lc, const kin::Motion& m, std::ostream& out) {
  if (const auto* sc = dynamic_cast<const kin::SkeletonCharacter*>(lc.character.get())) {
    kin::Bvh b = sc->motion_to_bvh(m);
    for (int t = 0; t < b.num_frames; ++t) {
      for (int c = 0; c < b.num_channels; ++c) out << (c ? " " : "") << b.frame(t)[c];
      out << "\n";
    }
  } else if (const auto* mc = dynamic_cast<const kin::MjcfCharacter*>(lc.character.get())) {
    const int nq = static_cast<int>(kin::qpos_column_names(mc->model()).size());
    std::vector<double> q(static_cast<size_t>(nq));
    for (const kin::Pose& p : m.frames) {
      mc->pose_to_qpos(p, q.data());
      for (int c = 0; c < nq; ++c) out << (c ? "," : "") << q[c];
      out << "\n";
    }
  }
  out.flush();
}

kin::Motion run_hops(const std::vector<Hop>& hops, const kin::Motion& input, RetargetOptions o) {
  kin::Motion m = input;
  for (const Hop& h : hops) {
    o.reverse = h.reverse;
    m = retarget_motion(*h.run, m, o);
  }
  return m;
}

void add_retarget(CLI::App& app) {
  auto* cmd = app.add_subcommand("retarget", "Retarget a motion with a trained codebook flow");
  static std::string model, input, out, via, condition = "null", stitch = "tokens";
  static double guidance = 1.0;
  static bool reverse = false, stream = false;
  static int steps = 16, samples = 0, threads = 0, candidates = 1;
  static uint64_t seed = 0;
  cmd->add_option("--model", model, "train-flow run directory")->required();
  cmd->add_option("--input", input, "input motion (.bvh or qpos .csv of the model's input character)");
  cmd->add_option("--condition", condition, "condition name (null: unconditional)")->default_val("null");
  cmd->add_option("--guidance", guidance, "guidance scale gamma (Eq. 10)")->default_val(1.0);
  cmd->add_option("--out", out, "output motion (.bvh for skeleton targets, .csv for MJCF targets)");
  cmd->add_flag("--reverse", reverse, "run the model target -> source");
  cmd->add_option("--via", via, "a second train-flow run: chain the first model's output through it");
  cmd->add_option("--steps", steps, "Euler steps")->default_val(16);
  cmd->add_option("--samples", samples, "number of sampled variations (0: the most likely tokens)")->default_val(0);
  cmd->add_option("--seed", seed, "seed of the first variation")->default_val(0);
  cmd->add_option("--candidates", candidates,
                  "decode K token proposals per window and keep the one whose features are closest to the condition "
                  "(discrete runs; 1: the sampler's tokens alone; docs/results.md has the trade-off)")
      ->default_val(1)
      ->check(CLI::PositiveNumber);
  cmd->add_option("--stitch", stitch,
                  "how windows join: tokens (consecutive windows share their overlapping tokens; each window decoded, "
                  "frames blended), tokens-one-pass (the same tokens decoded in one pass) or crossfade (windows "
                  "retargeted independently, frames blended)")
      ->default_val("tokens")
      ->check(CLI::IsMember({"tokens", "tokens-one-pass", "crossfade"}));
  cmd->add_flag("--stream", stream, "frames on stdin -> frames on stdout as they become final (token stitching: at most W + 1 frames behind per hop)");
  cmd->add_option("--threads", threads, "OpenMP threads (0: the default)")->default_val(0);
  cmd->callback([] {
    if (threads > 0) set_num_threads(threads);
    FlowRun first = load_flow_run(model);
    FlowRun second;
    std::vector<Hop> hops{{&first, reverse}};
    const kin::LoadedCharacter& in_lc = input_character(first, reverse);
    if (!via.empty()) {
      second = load_flow_run(via);
      const std::string mid = output_character(first, reverse).character->name();
      hops.push_back({&second, hop_direction(second, mid, "--via")});
    }
    const kin::LoadedCharacter& out_lc = output_character(*hops.back().run, hops.back().reverse);
    RetargetOptions o;
    o.condition = condition;
    o.guidance = guidance;
    o.steps = steps;
    o.seed = seed;
    o.sample = samples > 0;
    o.candidates = candidates;
    o.stitching = parse_stitching(stitch);
    bool token_stream = o.stitching != Stitching::crossfade;
    for (const Hop& h : hops) token_stream = token_stream && !h.run->is_continuous();
    if (stream && token_stream) {
      std::vector<StreamRetargeter> chain;
      for (const Hop& h : hops) {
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
        if (!is_frame_line(line)) continue;
        kin::Motion one;
        one.fps = first.pair.fps;
        one.frames.push_back(parse_frame(in_lc, line, lineno));
        pass(std::move(one), false);
      }
      kin::Motion none;
      none.fps = first.pair.fps;
      pass(std::move(none), true);
      return;
    }
    if (stream) {
      const int64_t W = first.pair.window;
      kin::Motion chunk;
      chunk.fps = first.pair.fps;
      std::string line;
      int64_t lineno = 0;
      auto flush = [&] {
        if (chunk.frames.empty()) return;
        write_frames(out_lc, run_hops(hops, chunk, o), std::cout);
        chunk.frames.clear();
      };
      while (std::getline(std::cin, line)) {
        ++lineno;
        if (!is_frame_line(line)) continue;
        chunk.frames.push_back(parse_frame(in_lc, line, lineno));
        if (int64_t(chunk.frames.size()) == W) flush();
      }
      flush();
      return;
    }
    if (input.empty() || out.empty()) throw std::runtime_error("--input and --out are required (unless --stream)");
    const kin::Motion motion = vq::read_character_motion(in_lc, input, first.pair.fps);
    const int n = std::max(1, samples);
    for (int i = 0; i < n; ++i) {
      o.seed = seed + static_cast<uint64_t>(i);
      const kin::Motion result = run_hops(hops, motion, o);
      const std::string path = variation_path(out, i, samples);
      vq::write_character_motion(out_lc, result, path);
      std::fprintf(stderr, "retarget: %s -> %s: %zu frames -> %s\n", in_lc.character->name().c_str(),
                   out_lc.character->name().c_str(), result.frames.size(), path.c_str());
    }
  });
}

}  // namespace

MF_REGISTER_COMMAND(add_retarget);
