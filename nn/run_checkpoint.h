// Reading back what a training run left: the checkpoint that a model loader takes either as a
// run directory (its latest checkpoint, as --resume finds it) or as a checkpoint file, refused
// unless the run that wrote it was of the expected kind (vq/load_tokenizer.cpp, flow/retarget.cpp).
#pragma once
#include <string>

#include "nn/checkpoint.h"

namespace mf {

struct RunCheckpoint {
  Checkpoint checkpoint;
  std::string file;  // the checkpoint read
};

// `run_dir_or_file`'s checkpoint whose config "kind" is `kind`; `what` names the checkpoint and
// `command` the run in messages ("tokenizer", "train-vq"). Throws std::runtime_error naming the
// path when a directory holds no checkpoint or the kind differs.
RunCheckpoint load_run_checkpoint(const std::string& run_dir_or_file, const std::string& kind, const std::string& what,
                                  const std::string& command);

}  // namespace mf
