// What the Python module's translation units share: the Python-side handles of engine objects
// (a character, a motion of a character) and the NumPy conversions. Arrays come in as C-ordered
// float64 / float32 / int32 (py::array_t with forcecast: no copy when the caller's array already
// is one) and go out without a copy: a std::vector or a Tensor is moved into a capsule that owns
// it, and the array views its data. Everything is row-major (C order), as in the engine.
// One bind_* function per translation unit (pybind11 compiles slowly: few, large files).
#pragma once
#include <memory>
#include <string>
#include <vector>

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "core/tensor.h"
#include "kinematics/character/character.h"
#include "kinematics/character/spec.h"

namespace mf::py_module {

namespace py = pybind11;

// A character (with its spec); shared by every Motion of it and by the models that own it.
struct PyCharacter {
  std::shared_ptr<const kin::LoadedCharacter> lc;
  const kin::Character& character() const { return *lc->character; }
};

// A clip of poses of one character.
struct PyMotion {
  kin::Motion motion;
  std::shared_ptr<const kin::LoadedCharacter> lc;
};

template <class T>
using CArray = py::array_t<T, py::array::c_style | py::array::forcecast>;

// `values` as an array of `shape` (product = values.size()), owning the vector's buffer.
template <class T>
py::array_t<T> vector_to_numpy(std::vector<T>&& values, const std::vector<py::ssize_t>& shape) {
  auto* owned = new std::vector<T>(std::move(values));
  py::capsule base(owned, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  return py::array_t<T>(shape, owned->data(), base);
}

// A contiguous copy of `t` (or t itself) as an array of its shape, owning the tensor.
template <class T>
py::array_t<T> tensor_to_numpy(const BasicTensor<T>& t) {
  auto* owned = new BasicTensor<T>(t.contiguous());
  py::capsule base(owned, [](void* p) { delete static_cast<BasicTensor<T>*>(p); });
  std::vector<py::ssize_t> shape(owned->ndim());
  for (int i = 0; i < owned->ndim(); ++i) shape[i] = owned->size(i);
  return py::array_t<T>(shape, owned->data(), base);
}

// A [rows, cols] array's values as a Tensor (one copy: the engine's tensors live in its pool).
// Throws std::invalid_argument naming `what` for another number of dimensions or columns
// (cols < 0: any).
Tensor numpy_to_tensor(const CArray<float>& a, int64_t cols, const std::string& what);
// Checks a is [rows, cols] (cols < 0: any) and returns rows.
int64_t check_matrix(const py::array& a, int64_t cols, const std::string& what);

// The motion's frames as `rows` [T, C] of the character's native file (BVH channels / qpos).
PyMotion motion_from_rows(const std::shared_ptr<const kin::LoadedCharacter>& lc, const CArray<double>& rows, double fps);
// A Motion argument given as a Motion or as a path of a motion file of `lc` (read at `fps`).
PyMotion motion_argument(const py::object& motion_or_path, const std::shared_ptr<const kin::LoadedCharacter>& lc,
                         double fps, const std::string& what);

void bind_kinematics(py::module_& m);  // Bvh, Character, Motion, Dataset, condition features
void bind_models(py::module_& m);      // Tokenizer, Retargeter, ModelFile
void bind_training(py::module_& m);    // train_vq, train_flow

}  // namespace mf::py_module
