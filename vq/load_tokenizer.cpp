// Loading a trained tokenizer from its run directory or a checkpoint (see load_tokenizer.h).
#include "vq/load_tokenizer.h"

#include <filesystem>
#include <stdexcept>

#include "nn/checkpoint.h"
#include "nn/training_utils.h"

namespace mf::vq {

LoadedTokenizer load_tokenizer(const std::string& path) {
  namespace fs = std::filesystem;
  std::string file = path;
  if (fs::is_directory(path)) {
    RunDir run(path, false);
    auto p = run.find_resume_checkpoint();
    if (!p) throw std::runtime_error(path + ": no checkpoint in " + run.checkpoint_dir() + " (is it a train-vq run directory?)");
    file = *p;
  }
  Checkpoint ck = load_checkpoint(file);
  if (!ck.config.is_object() || ck.config.value("kind", "") != "vq-tokenizer")
    throw std::runtime_error(file + ": not a tokenizer checkpoint (config kind '" +
                             (ck.config.is_object() ? ck.config.value("kind", "") : std::string()) +
                             "', expected 'vq-tokenizer')");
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

}  // namespace mf::vq
