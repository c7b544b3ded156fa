// The `moreflow` Python module (pybind11): the engine's C++ API for Python users. This file
// holds the module itself, its docstring, the version and thread functions and the error
// mapping; the classes are bound in bind_kinematics.cpp, bind_models.cpp and bind_training.cpp.
// Errors: std::invalid_argument (a bad argument, shape or name) raises ValueError; every other
// engine error (a file that cannot be read, a malformed file, a model mismatch) raises
// moreflow.Error (a RuntimeError); both carry the engine's message.
#include <stdexcept>

#include "core/parallel.h"
#include "core/version.h"
#include "python/bindings.h"

namespace {

const char* kModuleDoc = R"(moreflow: unpaired motion retargeting (VQ-VAE tokenizers + discrete codebook flow).

Everything is the C++ engine's; arrays are NumPy, C order (row-major), float64 for poses and
condition features, float32 for motion features, int32 for codes.

  Character(name)            a built-in character ('human', 'small-humanoid', 't1', ...) or a spec file
  Character.read_motion(p)   a .bvh / qpos .csv of it -> Motion (.rows, .qpos, .save(.bvh/.csv/.npz))
  Character.forward_kinematics, encode_features, decode_features, condition_features (Phi)
  read_bvh / write_bvh       raw BVH files (Bvh.values: the frame values, no copy)
  Dataset(path)              a dataset file: clips, parts, features, windows
  Tokenizer(run)             a train-vq run: encode / decode / reconstruct
  Retargeter(run_or_mfm)     a train-flow run or an exported .mfm: retarget, variations, retarget_window
  ModelFile(mfm)             an .mfm's feature-frame API (the C inference library)
  train_vq, train_flow       training runs with a progress callback

Example (a trained human -> T1 run; README "Python"):

  import moreflow
  r = moreflow.Retargeter("runs/flow-human-t1", models_root=["../shared/data", "../shared/data/models"])
  walk = r.source.read_motion("walk.bvh", fps=r.fps)
  t1 = r.retarget(walk, condition="root-vel", guidance=2.0)
  qpos = t1.qpos                      # [T, nq], MuJoCo order
  t1.save("walk_t1.npz")              # fps, root_pos, root_quat (wxyz), joint_names, joint_pos, body_*_w
)";

}  // namespace

PYBIND11_MODULE(moreflow, m) {
  namespace py = pybind11;
  using namespace mf::py_module;
  m.doc() = kModuleDoc;
  m.attr("__version__") = mf::version_string();
  static py::exception<std::runtime_error> error(m, "Error", PyExc_RuntimeError);
  error.doc() = "An engine error (file, format, model); the message names the file or function.";
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const py::error_already_set&) {
      throw;  // a Python exception (a callback's) goes through unchanged
    } catch (const std::invalid_argument& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    } catch (const py::builtin_exception&) {
      throw;
    } catch (const std::out_of_range& e) {
      PyErr_SetString(PyExc_IndexError, e.what());
    } catch (const std::exception& e) {
      error(e.what());
    }
  });
  m.def("num_threads", &mf::num_threads, "The engine's thread count (OpenMP).");
  m.def("set_num_threads", &mf::set_num_threads, py::arg("threads"), "Sets the engine's thread count for the process.");
  bind_kinematics(m);
  bind_models(m);
  bind_training(m);
}
