// A run directory's or a checkpoint file's checkpoint of an expected kind (see run_checkpoint.h).
#include "nn/run_checkpoint.h"

#include <filesystem>
#include <stdexcept>

#include "nn/training_utils.h"

namespace mf {

RunCheckpoint load_run_checkpoint(const std::string& path, const std::string& kind, const std::string& what,
                                  const std::string& command) {
  namespace fs = std::filesystem;
  RunCheckpoint r;
  r.file = path;
  if (fs::is_directory(path)) {
    RunDir run(path, false);
    auto p = run.find_resume_checkpoint();
    if (!p)
      throw std::runtime_error(path + ": no checkpoint in " + run.checkpoint_dir() + " (is it a " + command +
                               " run directory?)");
    r.file = *p;
  }
  r.checkpoint = load_checkpoint(r.file);
  const nlohmann::json& config = r.checkpoint.config;
  if (!config.is_object() || config.value("kind", "") != kind)
    throw std::runtime_error(r.file + ": not a " + what + " checkpoint (config kind '" +
                             (config.is_object() ? config.value("kind", "") : std::string()) + "', expected '" + kind +
                             "')");
  return r;
}

}  // namespace mf
