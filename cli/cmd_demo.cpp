// `moreflow demo [--out DIR] [--full] [--source DIR --source-character SPEC] [--targets A,B]`:
// the main job, end to end, on the embedded defaults (no motion capture needed):
//
//   synth (human clips) -> prepare (human source + held-out eval; each target by IK from
//   disjoint clips) -> train-vq per character -> train-flow human -> each target ->
//   retarget unseen clips under two conditions -> eval (flow vs IK vs NN retrieval) ->
//   view pages -> plots -> one real CMU clip (Debian's assimp-testmodels) through IK, the
//   reverse model and a chain -> a summary of what was written where.
//
// Every stage runs the same subcommand a user would type (it is printed first as
// `$ moreflow ...`), in this process, so the demo doubles as a worked example. The quick
// schedules (assets/configs/vq-demo.json, flow-demo.json) keep the whole run near 10 minutes on
// 2 cores; --full uses the cpu configs instead. --source DIR runs the same pipeline on real BVH
// data (e.g. --source ../shared/data/mocap/bandai_namco --source-character bandai-human
// --categories INDEX.csv --models-root ../shared/data --targets t1,spot).
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "cli/command_registry.h"
#include "kinematics/formats/embedded_assets.h"
#include "kinematics/character/spec.h"
#include "viz/viewer_page.h"

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

struct DemoOptions {
  std::string out = "out/demo";
  bool full = false;
  std::string source;                  // real BVH folder (empty: synthesise)
  std::string source_character = "human";
  std::string categories;              // clip -> category list for real data
  std::vector<std::string> targets = {"small-humanoid", "quadruped-arm"};
  std::vector<std::string> roots;      // --models-root
  std::string real_clip = "/usr/share/assimp/models/BVH/01_01.bvh";
  int clips = 120;
  uint64_t seed = 1;
};

double since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

bool has_command(const std::string& name) {
  CLI::App probe;
  for (auto adder : mf::cli::command_registry()) adder(probe);
  for (const auto* sub : probe.get_subcommands({})) {
    if (sub->get_name() == name) return true;
  }
  return false;
}

// Runs `moreflow args...` in this process (a fresh CLI::App with every registered command).
void run_moreflow(const std::vector<std::string>& args) {
  std::string line = "$ moreflow";
  for (const auto& a : args) line += " " + a;
  std::printf("%s\n", line.c_str());
  std::fflush(stdout);
  CLI::App app{"moreflow"};
  app.require_subcommand(1, 1);
  for (auto adder : mf::cli::command_registry()) adder(app);
  std::vector<std::string> reversed(args.rbegin(), args.rend());  // CLI11 takes them last-first
  try {
    app.parse(reversed);
  } catch (const CLI::ParseError& e) {
    throw std::runtime_error("demo: `" + line.substr(2) + "`: " + e.what());
  }
  std::fflush(stdout);
}

std::vector<std::string> with_roots(std::vector<std::string> args, const DemoOptions& o) {
  for (const auto& r : o.roots) {
    args.push_back("--models-root");
    args.push_back(r);
  }
  return args;
}

// Skeleton characters read and write BVH, MJCF characters qpos CSV.
std::string motion_ext(const std::string& character, const DemoOptions& o) {
  const mf::kin::LoadedCharacter lc =
      mf::kin::load_character_by_name(character, mf::kin::search_paths_with_env({o.roots.begin(), o.roots.end()}));
  return mf::kin::motion_file_extension(lc.character->motion_file_format());
}

void run_demo(const DemoOptions& o) {
  const auto t_all = Clock::now();
  const fs::path out(o.out);
  fs::create_directories(out);
  const std::string vq_cfg = o.full ? "cpu" : "demo", flow_cfg = o.full ? "cpu" : "demo";
  const bool synthetic = o.source.empty();
  const std::string src = o.source_character;
  std::vector<std::pair<std::string, std::string>> written;  // what, where
  std::vector<std::pair<std::string, double>> stage_times;
  int stage = 0;
  const int stages = 9;
  auto begin_stage = [&](const std::string& what) {
    std::printf("\n== %d/%d %s   [%.0f s elapsed]\n", ++stage, stages, what.c_str(), since(t_all));
    std::fflush(stdout);
    return Clock::now();
  };

  // 1. motion
  auto t = begin_stage(synthetic ? "synthesise " + std::to_string(o.clips) + " human clips (walks, runs, turns, jumps, gestures)"
                                 : "real source motion from " + o.source);
  std::string motion_dir = o.source;
  if (synthetic) {
    motion_dir = (out / "synth").string();
    run_moreflow({"synth", "--clips", std::to_string(o.clips), "--seed", std::to_string(o.seed), "--out", motion_dir});
    written.push_back({"synthesised human clips (BVH + clips.csv)", motion_dir});
  }
  stage_times.push_back({"motion", since(t)});

  // 2. datasets: one split of the clips, disjoint parts for source/eval and the targets.
  t = begin_stage("datasets: " + src + " (source + held-out eval) and each target by IK from disjoint clips");
  std::vector<std::string> common = {"--source", motion_dir, "--split", "ratio=0.25:0.65:0.1,seed=" + std::to_string(o.seed),
                                     "--quiet"};
  if (synthetic) common.push_back("--require-category");
  if (!o.categories.empty()) common.insert(common.end(), {"--categories", o.categories, "--require-category"});
  if (!synthetic) common.insert(common.end(), {"--source-character", src});
  auto dataset_of = [&](const std::string& c) { return (out / (c + ".mfd")).string(); };
  {
    auto args = common;
    args.insert(args.begin(), "prepare");
    args.insert(args.end(), {"--character", src, "--keep", "source,eval", "--out", dataset_of(src)});
    run_moreflow(with_roots(args, o));
    written.push_back({"source dataset (" + src + ")", dataset_of(src)});
  }
  for (const auto& tgt : o.targets) {
    auto args = common;
    args.insert(args.begin(), "prepare");
    args.insert(args.end(), {"--character", tgt, "--keep", "target,eval", "--out", dataset_of(tgt)});
    run_moreflow(with_roots(args, o));
    written.push_back({"target dataset (" + tgt + ", IK)", dataset_of(tgt)});
  }
  stage_times.push_back({"datasets", since(t)});

  // 3. tokenizers
  t = begin_stage("tokenizers (" + vq_cfg + " config), one per character");
  auto vq_run = [&](const std::string& c) { return (out / ("vq-" + c)).string(); };
  std::vector<std::string> characters = {src};
  characters.insert(characters.end(), o.targets.begin(), o.targets.end());
  for (const auto& c : characters) {
    run_moreflow({"train-vq", "--dataset", dataset_of(c), "--config", vq_cfg, "--out", vq_run(c)});
    written.push_back({"tokenizer run " + c + " (log.csv, checkpoints)", vq_run(c)});
  }
  stage_times.push_back({"tokenizers", since(t)});

  // 4. codebook flows
  t = begin_stage("codebook flow " + src + " -> each target (" + flow_cfg + " config)");
  auto flow_run = [&](const std::string& tgt) { return (out / ("flow-" + src + "-" + tgt)).string(); };
  for (const auto& tgt : o.targets) {
    run_moreflow({"train-flow", "--source-tokenizer", vq_run(src), "--target-tokenizer", vq_run(tgt), "--source-data",
                  dataset_of(src), "--target-data", dataset_of(tgt), "--config", flow_cfg, "--out", flow_run(tgt)});
    written.push_back({"flow run " + src + " -> " + tgt, flow_run(tgt)});
  }
  stage_times.push_back({"flows", since(t)});

  // 5. retarget unseen clips under two conditions
  t = begin_stage("retarget unseen clips under two conditions (root velocity; right-arm pose)");
  const std::vector<std::string> conditions = {"root-vel", "local-ee:right-arm"};
  const fs::path heldout = out / "heldout";
  std::vector<std::string> inputs;
  if (synthetic) {
    run_moreflow({"synth", "--clips", "2", "--seed", "977", "--kinds", "walk,wave-right+walk", "--out", heldout.string()});
    for (const auto& e : fs::directory_iterator(heldout))
      if (e.path().extension() == ".bvh") inputs.push_back(e.path().string());
  } else {
    // the first two held-out clips of the source dataset
    run_moreflow({"export", dataset_of(src), "--split", "eval", "--motions", heldout.string()});
    for (const auto& e : fs::directory_iterator(heldout))
      if (e.path().extension() == ".bvh") inputs.push_back(e.path().string());
    if (inputs.size() > 2) inputs.resize(2);
  }
  std::sort(inputs.begin(), inputs.end());
  const fs::path rt = out / "retargeted";
  fs::create_directories(rt);
  struct Retargeted {
    std::string input, target, condition, path;
  };
  std::vector<Retargeted> results;
  for (const auto& tgt : o.targets) {
    for (const auto& in : inputs) {
      for (const auto& cond : conditions) {
        std::string tag = cond;
        for (char& ch : tag)
          if (ch == ':') ch = '_';
        const std::string path =
            (rt / (fs::path(in).stem().string() + "_" + tgt + "_" + tag + motion_ext(tgt, o))).string();
        run_moreflow({"retarget", "--model", flow_run(tgt), "--input", in, "--condition", cond, "--guidance", "2", "--out",
                      path});
        results.push_back({in, tgt, cond, path});
      }
    }
  }
  written.push_back({std::to_string(results.size()) + " retargeted clips (qpos CSV / BVH)", rt.string()});
  stage_times.push_back({"retarget", since(t)});

  // 6. evaluation against the baselines on the held-out clips
  t = begin_stage("evaluate on the held-out clips: flow vs IK retargeting vs nearest-neighbour retrieval");
  if (has_command("eval")) {
    for (const auto& tgt : o.targets) {
      for (const auto& cond : conditions) {
        std::string tag = cond;
        for (char& ch : tag)
          if (ch == ':') ch = '_';
        const std::string json = (out / ("eval-" + tgt + "-" + tag + ".json")).string();
        run_moreflow(with_roots({"eval", "--source-data", dataset_of(src), "--target-data", dataset_of(tgt), "--model",
                                 "moreflow=" + flow_run(tgt), "--baseline", "ik", "--baseline", "nn", "--baseline",
                                 "still", "--baseline", "tokenizer", "--condition", cond,
                                 "--guidance", "2", "--out", json},
                                o));
        written.push_back({"metric table " + tgt + " / " + cond + " (JSON; Markdown printed above)", json});
      }
    }
  } else {
    std::printf("(this build has no `eval` command; skipped)\n");
  }
  stage_times.push_back({"eval", since(t)});

  // 7. viewer pages
  t = begin_stage("viewer pages (open in any browser, no network needed)");
  if (has_command("view")) {
    // The robot panels inline three.js (Debian libjs-three); without it the pages draw sticks.
    const bool three = fs::is_regular_file(mf::viz::three_js_path());
    if (!three)
      std::printf("(no three.js at %s, Debian package libjs-three: the pages draw the robots as stick figures)\n",
                  mf::viz::three_js_path().c_str());
    for (const auto& tgt : o.targets) {
      for (const auto& r : results) {
        if (r.target != tgt || r.condition != conditions[0]) continue;
        const std::string page = (out / ("view-" + tgt + ".html")).string();
        std::vector<std::string> args = {"view", "--source", r.input, "--source-character", src, "--target", r.path,
                                         "--character", tgt, "--condition", r.condition, "--out", page};
        if (!three) args.push_back("--sticks");
        run_moreflow(with_roots(args, o));
        written.push_back({"viewer page " + src + " vs " + tgt, page});
        break;
      }
    }
  } else {
    std::printf("(this build has no `view` command; skipped)\n");
  }
  stage_times.push_back({"view", since(t)});

  // 8. training curves
  t = begin_stage("training curves (SVG)");
  if (has_command("plot")) {
    for (const auto& c : characters) run_moreflow({"plot", vq_run(c)});
    for (const auto& tgt : o.targets) run_moreflow({"plot", flow_run(tgt)});
    written.push_back({"training curves", "<run>/plots/*.svg"});
  } else {
    std::printf("(this build has no `plot` command; skipped)\n");
  }
  stage_times.push_back({"plot", since(t)});

  // 9. one real clip: CMU capture -> (IK) first target -> (reverse flow) human -> (flow) second target
  t = begin_stage("a real capture clip (CMU, Debian package assimp-testmodels) through IK, reverse and a chain");
  if (synthetic && o.targets.size() >= 2 && fs::exists(o.real_clip)) {
    const std::string a = o.targets[0], b = o.targets[1];
    const std::string ik_ds = (out / "cmu-clip.mfd").string(), ik_dir = (out / "cmu-clip").string();
    // The built-in cmu-human spec takes its skeleton from a clip of the full CMU set; this one
    // uses the clip's own skeleton (same joint names, this subject's bone lengths).
    nlohmann::json spec = nlohmann::json::parse(mf::kin::embedded_asset("characters/cmu-human.json"));
    spec["source"]["bvh"] = fs::absolute(o.real_clip).string();
    const std::string spec_path = (out / "cmu-human-clip.json").string();
    {
      std::ofstream f(spec_path);
      f << spec.dump(2) << "\n";
      if (!f) throw std::runtime_error(spec_path + ": cannot write");
    }
    run_moreflow(with_roots({"prepare", "--source", o.real_clip, "--source-character", spec_path, "--character", a,
                             "--keep", "all", "--quiet", "--out", ik_ds},
                            o));
    run_moreflow({"export", ik_ds, "--motions", ik_dir});
    std::string ik_clip;
    for (const auto& e : fs::directory_iterator(ik_dir)) ik_clip = e.path().string();
    const std::string chained = (out / ("cmu-clip_" + b + motion_ext(b, o))).string();
    run_moreflow({"retarget", "--model", flow_run(a), "--reverse", "--via", flow_run(b), "--input", ik_clip, "--condition", "root-vel",
                  "--guidance", "2", "--out", chained});
    written.push_back({"CMU 01_01 on " + a + " by IK", ik_clip});
    written.push_back({"CMU 01_01: " + a + " -> " + src + " (reverse) -> " + b + " (chain)", chained});
    if (has_command("view")) {
      const std::string page = (out / "view-cmu-clip.html").string();
      run_moreflow(with_roots({"view", "--source", o.real_clip, "--source-character", spec_path, "--target", chained,
                               "--character", b, "--condition", "root-vel", "--fps", "30", "--out", page},
                              o));
      written.push_back({"viewer page CMU clip vs " + b, page});
    }
  } else if (!synthetic) {
    std::printf("(real source data given: skipped)\n");
  } else if (!fs::exists(o.real_clip)) {
    std::printf("%s is not present: install the Debian package assimp-testmodels to retarget a real CMU clip "
                "(skipped)\n",
                o.real_clip.c_str());
  } else {
    std::printf("(needs two targets; skipped)\n");
  }
  stage_times.push_back({"real clip", since(t)});

  std::printf("\n== demo finished in %.0f s (%.1f min)\n", since(t_all), since(t_all) / 60.0);
  std::printf("stage times:");
  for (const auto& [name, s] : stage_times) std::printf(" %s %.0f s;", name.c_str(), s);
  std::printf("\nwritten:\n");
  for (const auto& [what, where] : written) std::printf("  %-58s %s\n", what.c_str(), where.c_str());
}

// The demo's options as parsed: --targets stays text until the run.
struct DemoArgs {
  DemoOptions demo;
  std::string targets;  // comma-separated; empty: demo.targets' default
};

void run_demo_args(const DemoArgs& a) {
  DemoOptions o = a.demo;
  if (!a.targets.empty()) {
    o.targets.clear();
    std::stringstream ss(a.targets);
    std::string t;
    while (std::getline(ss, t, ','))
      if (!t.empty()) o.targets.push_back(t);
  }
  if (o.targets.empty()) throw std::invalid_argument("--targets: give at least one target character");
  run_demo(o);
}

void add_demo(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<DemoArgs>(
      app, "demo",
      "The whole pipeline on the embedded defaults: synth, datasets, tokenizers, flows, retarget, eval, viewer", run_demo_args);
  cmd->add_option("--out", a->demo.out, "output folder")->capture_default_str();
  cmd->add_flag("--full", a->demo.full, "the cpu configs' schedules instead of the quick demo ones (about an hour)");
  cmd->add_option("--source", a->demo.source, "real BVH folder or list instead of synthesised motion");
  cmd->add_option("--source-character", a->demo.source_character, "character spec of --source")->capture_default_str();
  cmd->add_option("--categories", a->demo.categories, "clip -> category list for --source (see `prepare --categories`)");
  cmd->add_option("--targets", a->targets, "comma-separated target characters (default small-humanoid,quadruped-arm)");
  cmd->add_option("--models-root", a->demo.roots, "folder to resolve specs' relative paths against (repeatable)");
  cmd->add_option("--clips", a->demo.clips, "synthesised clips")->capture_default_str();
  cmd->add_option("--seed", a->demo.seed, "seed of the synthesiser and the split")->capture_default_str();
  cmd->add_option("--real-clip", a->demo.real_clip, "CMU BVH clip for the last stage")->capture_default_str();
}

}  // namespace

MF_REGISTER_COMMAND(add_demo);
