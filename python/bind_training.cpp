// The training entry points of the Python module: train_vq and train_flow, the runs `moreflow
// train-vq` / `moreflow train-flow` make from the same arguments (vq/dataset_training.h,
// flow/dataset_training.h), with a Python progress callback. Training runs with the GIL
// released; the callback takes it back once per step. An exception raised by the callback stops
// the run after that step (no checkpoint of it; the last periodic checkpoint stays, so
// resume=True continues from there) and propagates to the caller unchanged; so does Ctrl-C
// (KeyboardInterrupt, checked after every step).
#include <cstdio>
#include <map>
#include <stdexcept>

#include "core/parallel.h"
#include "flow/continuous_trainer.h"
#include "flow/dataset_training.h"
#include "flow/train_flow.h"
#include "python/bindings.h"
#include "vq/dataset_training.h"
#include "vq/trainer.h"

namespace mf::py_module {

namespace {

// Thrown through the trainer when the Python callback raised; the Python error waits in `error`.
struct CallbackRaised : std::exception {
  const char* what() const noexcept override { return "the progress callback raised"; }
};

// The trainer's ProgressCallback: under the GIL, checks for a signal (Ctrl-C raises
// KeyboardInterrupt) and calls `fn(step, total, values)` when one was given.
struct PythonProgress {
  py::object fn;
  std::unique_ptr<py::error_already_set> error;
  ProgressCallback callback() {
    return [this](int64_t step, int64_t total, const NamedValues& values) {
      py::gil_scoped_acquire gil;
      try {
        if (PyErr_CheckSignals() != 0) throw py::error_already_set();
        if (fn.is_none()) return;
        py::dict d;
        for (const auto& [name, value] : values) d[py::str(name)] = value;
        fn(step, total, d);
      } catch (py::error_already_set& e) {
        error = std::make_unique<py::error_already_set>(std::move(e));
        throw CallbackRaised();
      }
    };
  }
  // Runs `train` without the GIL; re-raises the callback's Python error.
  template <class F>
  auto run(F&& train) {
    try {
      py::gil_scoped_release release;
      return train();
    } catch (const CallbackRaised&) {
      throw *error;
    }
  }
};

// The run options both trainers take from the Python call (vq::VqRunOptions, flow::FlowRunOptions).
template <typename RunOptions>
RunOptions python_run_options(const std::string& out, bool resume, const nlohmann::json& identity, bool verbose,
                              PythonProgress& progress) {
  RunOptions o;
  o.run_dir = out;
  o.resume = resume;
  o.identity = identity;
  o.progress_out = verbose ? stderr : nullptr;
  o.on_progress = progress.callback();
  return o;
}

py::dict train_vq(const std::string& dataset, const std::string& out, const std::string& config, int64_t iterations,
                  bool resume, int window_stride, int threads, const py::object& callback, bool verbose) {
  if (threads > 0) set_num_threads(threads);
  PythonProgress progress{callback, nullptr};
  vq::VqTrainResult r = progress.run([&] {
    const kin::Dataset ds = kin::Dataset::load(dataset);
    const vq::VqDatasetTraining t = vq::vq_training_from_dataset(ds, dataset, config, iterations, window_stride);
    return vq::train_vq(t.cfg, t.data, python_run_options<vq::VqRunOptions>(out, resume, t.identity, verbose, progress));
  });
  py::dict eval;
  eval["held_out"] = r.eval.held_out;
  eval["windows"] = r.eval.windows;
  eval["mpjpe_mm"] = r.eval.mpjpe_mm;
  eval["recon_loss"] = r.eval.recon_loss;
  eval["codes_used"] = r.eval.codes_used;
  eval["usage"] = r.eval.usage;
  eval["perplexity"] = r.eval.perplexity;
  py::dict d;
  d["run"] = out;
  d["steps"] = r.steps;
  d["seconds"] = r.seconds;
  d["loss"] = r.last_loss;
  d["recon"] = r.last_recon;
  d["commit"] = r.last_commit;
  d["perplexity"] = r.last_perplexity;
  d["eval"] = eval;
  return d;
}

py::dict train_flow(const std::string& source_tokenizer, const std::string& target_tokenizer, const std::string& source_data,
                    const std::string& target_data, const std::string& out, const std::string& config, int64_t iterations,
                    const std::vector<std::string>& conditions, const std::optional<std::map<std::string, double>>& weights,
                    bool resume, int threads, const py::object& callback, bool verbose) {
  if (threads > 0) set_num_threads(threads);
  PythonProgress progress{callback, nullptr};
  flow::FlowTrainResult r = progress.run([&] {
    flow::FlowConfig cfg = flow::flow_training_config(config, iterations, conditions, weights ? &*weights : nullptr);
    flow::check_continuous_single_process(cfg, 1, 1);
    const flow::FlowDatasetTraining t =
        flow::flow_training_from_datasets(cfg, source_tokenizer, target_tokenizer, source_data, target_data);
    if (verbose)
      for (const std::string& name : t.dropped_coupling_base)
        std::fprintf(stderr, "train_flow: coupling_base '%s' is not a condition of this pair (%s), left out\n",
                     name.c_str(), t.pair->target_lc.character->name().c_str());
    return flow::train_flow(cfg, t.data,
                            python_run_options<flow::FlowRunOptions>(out, resume, t.identity, verbose, progress));
  });
  py::dict d;
  d["run"] = out;
  d["steps"] = r.steps;
  d["seconds"] = r.seconds;
  d["loss"] = r.last.loss;
  d["l_fm"] = r.last.fm;
  d["l_feat"] = r.last.feat;
  d["coupling_cost"] = r.last.coupling_cost;
  return d;
}

}  // namespace

void bind_training(py::module_& m) {
  m.def("train_vq", &train_vq, py::arg("dataset"), py::arg("out"), py::arg("config") = "cpu", py::arg("iterations") = 0,
        py::arg("resume") = false, py::arg("window_stride") = 4, py::arg("threads") = 0, py::arg("callback") = py::none(),
        py::arg("verbose") = true,
        "Trains a character's tokenizer on a dataset file into the run directory `out` (`moreflow train-vq`).\n"
        "config: 'paper', 'cpu' or a .json file; iterations > 0 overrides its count; threads > 0 sets the engine's "
        "thread count (for the whole process). callback(step, total, values) is called after every step with the "
        "progress line's values (loss, rec, commit, pos, ppl, used); an exception it raises stops training and "
        "propagates. verbose: the progress line on stderr. Returns the final losses and the held-out evaluation.");
  m.def("train_flow", &train_flow, py::arg("source_tokenizer"), py::arg("target_tokenizer"), py::arg("source_data"),
        py::arg("target_data"), py::arg("out"), py::arg("config") = "cpu", py::arg("iterations") = 0,
        py::arg("conditions") = std::vector<std::string>{}, py::arg("condition_weights") = py::none(),
        py::arg("resume") = false, py::arg("threads") = 0, py::arg("callback") = py::none(), py::arg("verbose") = true,
        "Trains the codebook flow between two tokenizers on their datasets into `out` (`moreflow train-flow`).\n"
        "conditions: names replacing the config's set; condition_weights: {name: relative draw frequency}. "
        "callback(step, total, values) after every step (L_FM, L_feat, cost: running means); an exception it "
        "raises stops training and propagates. Returns the last step's losses.");
}

}  // namespace mf::py_module
