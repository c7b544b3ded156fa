// Loading a trained tokenizer from its run directory or a checkpoint (see load_tokenizer.h).
#include "vq/load_tokenizer.h"

#include <stdexcept>

#include "core/rng.h"
#include "nn/run_checkpoint.h"

namespace mf::vq {

LoadedTokenizer load_tokenizer(const std::string& path) {
  const auto [ck, file] = load_run_checkpoint(path, "vq-tokenizer", "tokenizer", "train-vq");
  VqArch arch;
  const auto& a = ck.config.at("arch");
  arch.input_dim = a.at("input_dim").get<int64_t>();
  arch.nb_code = a.at("nb_code").get<int64_t>();
  arch.code_dim = a.at("code_dim").get<int64_t>();
  arch.width = a.at("width").get<int64_t>();
  arch.depth = a.at("depth").get<int64_t>();
  arch.down_t = a.at("down_t").get<int64_t>();
  arch.stride_t = a.at("stride_t").get<int64_t>();
  arch.dilation_growth = a.at("dilation_growth").get<int64_t>();
  LoadedTokenizer t;
  t.model = std::make_shared<VqVae>(arch, 0);
  load_module_state(ck, *t.model);
  if (!t.model->quantizer->initialised()) throw std::runtime_error(file + ": the tokenizer's codebook was never initialised");
  t.model->eval();
  t.config = ck.config;
  t.step = ck.step;
  t.path = file;
  return t;
}

LoadedTokenizer random_tokenizer(const VqArch& arch, uint64_t model_seed, uint64_t codebook_seed,
                                 const std::string& character) {
  LoadedTokenizer t;
  t.model = std::make_shared<VqVae>(arch, model_seed);
  Tensor cb = Tensor::empty({arch.nb_code, arch.code_dim});
  Rng r(codebook_seed);
  for (int64_t i = 0; i < cb.numel(); ++i) cb.data()[i] = r.uniform(-1, 1);
  t.model->quantizer->set_codebook(cb);
  t.model->eval();
  t.model->freeze();
  t.path = "random-" + character;
  return t;
}

}  // namespace mf::vq
