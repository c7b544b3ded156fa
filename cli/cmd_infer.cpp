// `moreflow infer --model model.mfm --input frames.csv --out out.csv [--condition NAME --phi V,V,..]
//  [--guidance G] [--steps N] [--reverse] [--threads N] [--mmap] [--stride S]`: runs feature
// frames through the C inference library (infer/moreflow.h), exactly as examples/embed.c does,
// so the two outputs can be compared byte for byte. Input and output are feature CSVs
// (infer/feature_csv.h: header of channel names, one frame per line, de-normalised). A window of
// exactly W frames goes through mf_retarget_window; any other length through the stream API
// (mf_stream_push then mf_stream_flush, windows every --stride frames).
#include <cstdio>
#include <memory>
#include <string>
#include <vector>

#include "cli/command_registry.h"
#include "infer/feature_csv.h"
#include "infer/moreflow.h"

namespace {

void check(mf_status st) {
  if (st != MF_OK) throw std::runtime_error(mf_last_error());
}

struct InferArgs {
  std::string model;
  std::string input;
  std::string out;
  std::string condition = "null";
  std::vector<float> phi;
  float guidance = 1.0f;
  int steps = 16;
  int threads = 1;
  int stride = 0;
  bool reverse = false;
  bool map = false;
};

void run_infer(const InferArgs& a) {
  const mf::infer::FeatureCsv csv = mf::infer::read_feature_csv(a.input);
  mf_retargeter* r = nullptr;
  check(mf_retargeter_open(a.model.c_str(), a.threads, a.map ? MF_OPEN_MMAP : 0, &r));
  struct Closer {
    mf_retargeter* r;
    ~Closer() { mf_retargeter_close(r); }
  } closer{r};
  const mf_side in_side = a.reverse ? MF_TARGET : MF_SOURCE, out_side = a.reverse ? MF_SOURCE : MF_TARGET;
  std::vector<const char*> names;
  for (const auto& c : csv.channels) names.push_back(c.c_str());
  if (mf_retargeter_check_layout(r, in_side, names.data(), int32_t(names.size())) != MF_OK)
    throw std::runtime_error(a.input + ": " + mf_last_error());
  int32_t W = 0, Do = 0;
  check(mf_retargeter_window(r, &W, nullptr));
  check(mf_retargeter_feature_dim(r, out_side, &Do));
  std::vector<std::string> out_names(static_cast<size_t>(Do));
  for (int32_t c = 0; c < Do; ++c) {
    const char* n = nullptr;
    check(mf_retargeter_channel_name(r, out_side, c, &n));
    out_names[c] = n;
  }
  mf_retarget_options o = mf_retarget_options_default();
  o.condition = a.condition.c_str();
  o.phi = a.phi.empty() ? nullptr : a.phi.data();
  o.phi_dim = static_cast<int32_t>(a.phi.size());
  o.guidance = a.guidance;
  o.steps = a.steps;
  o.reverse = a.reverse ? 1 : 0;
  const int32_t T = static_cast<int32_t>(csv.frames()), Din = static_cast<int32_t>(csv.channels.size());
  std::vector<float> result(static_cast<size_t>(int64_t(T + W) * Do));
  int32_t frames_out = 0;
  if (T == W) {
    check(mf_retarget_window(r, &o, csv.values.data(), T, Din, result.data(), int64_t(result.size()), nullptr, nullptr));
    frames_out = T;
  } else {
    mf_stream* s = nullptr;
    check(mf_stream_create(r, &o, a.stride, &s));
    int32_t n = 0;
    mf_status st = mf_stream_push(s, csv.values.data(), T, Din, result.data(), T + W, &n);
    if (st == MF_OK) {
      frames_out = n;
      st = mf_stream_flush(s, result.data() + int64_t(frames_out) * Do, T + W - frames_out, &n);
      frames_out += n;
    }
    mf_stream_destroy(s);
    check(st);
  }
  mf::infer::write_feature_csv(a.out, out_names, result.data(), frames_out);
  std::printf("{\"input\": \"%s\", \"frames\": %d, \"out\": \"%s\", \"out_frames\": %d}\n", a.input.c_str(), T, a.out.c_str(),
              frames_out);
}

void add_infer(CLI::App& app) {
  auto [cmd, a] = mf::cli::add_command<InferArgs>(
      app, "infer", "Retarget feature frames with an exported model file (the C library's path)", run_infer);
  cmd->add_option("--model", a->model, "model file (moreflow export-model)")->required();
  cmd->add_option("--input", a->input, "feature CSV of the input character (header: channel names)")->required();
  cmd->add_option("--out", a->out, "feature CSV to write")->required();
  cmd->add_option("--condition", a->condition, "condition name")->capture_default_str();
  cmd->add_option("--phi", a->phi, "the condition's raw feature vector, comma-separated")->delimiter(',');
  cmd->add_option("--guidance", a->guidance, "classifier-free guidance")->capture_default_str();
  cmd->add_option("--steps", a->steps, "Euler steps")->capture_default_str();
  cmd->add_flag("--reverse", a->reverse, "target -> source");
  cmd->add_option("--threads", a->threads, "threads of the retargeter")->capture_default_str();
  cmd->add_flag("--mmap", a->map, "memory-map the model file");
  cmd->add_option("--stride", a->stride, "stream window stride in frames (0: window / 2)")->capture_default_str();
}

}  // namespace

MF_REGISTER_COMMAND(add_infer);
