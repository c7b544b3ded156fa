// libFuzzer target: .mfm model files through the public C API (infer/moreflow.h
// mf_retargeter_open), read into memory and memory-mapped (MF_OPEN_MMAP), each on the input as
// given and re-sealed (fuzz_support.h: size and xxHash64 fixed, so mutations reach the meta JSON
// and the tensor table). A bad file must fail with MF_ERR_BAD_FILE (or MF_ERR_IO /
// MF_ERR_NO_MEMORY / MF_ERR_UNSUPPORTED) and a message; a crash, a sanitizer report or
// MF_ERR_INTERNAL (an exception the API did not expect) is a finding. A file that opens is
// queried and retargets one window of zeros.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <vector>

#include "fuzz_support.h"
#include "infer/moreflow.h"

namespace {

void exercise(mf_retargeter* r) {
  int32_t frames = 0, din = 0, dout = 0, conditions = 0;
  double fps = 0;
  const char* name = nullptr;
  mf_retargeter_character(r, MF_SOURCE, &name);
  mf_retargeter_character(r, MF_TARGET, &name);
  mf_retargeter_window(r, &frames, &fps);
  mf_retargeter_feature_dim(r, MF_SOURCE, &din);
  mf_retargeter_feature_dim(r, MF_TARGET, &dout);
  for (int32_t c = 0; c < din; ++c) mf_retargeter_channel_name(r, MF_SOURCE, c, &name);
  mf_retargeter_condition_count(r, &conditions);
  for (int32_t c = 0; c < conditions; ++c) mf_retargeter_condition_name(r, c, &name);
  if (frames <= 0 || din <= 0 || dout <= 0 || int64_t(frames) * (din + dout) > (1 << 22)) return;
  std::vector<float> in(size_t(frames) * din, 0.0f), out(size_t(frames) * dout);
  mf_retarget_options o = mf_retarget_options_default();
  o.steps = 2;
  const mf_status s = mf_retarget_window(r, &o, in.data(), frames, din, out.data(), int64_t(out.size()), nullptr, nullptr);
  if (s == MF_ERR_INTERNAL) {
    std::fprintf(stderr, "fuzz_model_file: mf_retarget_window: MF_ERR_INTERNAL: %s\n", mf_last_error());
    std::abort();
  }
}

void open(const std::string& path, uint32_t flags) {
  mf_retargeter* r = nullptr;
  const mf_status s = mf_retargeter_open(path.c_str(), 1, flags, &r);
  if (s == MF_OK) {
    exercise(r);
    mf_retargeter_close(r);
    return;
  }
  if (r != nullptr || s == MF_ERR_INTERNAL || s == MF_ERR_ARGUMENT || mf_last_error()[0] == '\0') {
    std::fprintf(stderr, "fuzz_model_file: mf_retargeter_open: status %d, handle %p, message '%s'\n", int(s),
                 static_cast<void*>(r), mf_last_error());
    std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  mf::fuzz::read_as_given_and_sealed("fuzz.mfm", data, size, mf::fuzz::sealed_model_file, [](const std::string& path) {
    open(path, 0);
    open(path, MF_OPEN_MMAP);
  });
  return 0;
}
