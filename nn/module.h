// Module: the base of every layer and model. It owns a registry of named parameters (trainable
// leaves), buffers (non-trainable state saved in checkpoints, e.g. a quantizer's EMA sums) and
// child modules, and gives them hierarchical names like PyTorch's state_dict:
// "encoder.0.weight" is parameter "weight" of child "0" of child "encoder".
//
// What it is not: a graph or an executor. forward() is an ordinary virtual call that runs core
// ops (define-by-run autograd records the tape). Modules are not copyable; children are held by
// shared_ptr and a module can have at most one parent.
//
//   struct Block : Module {
//     std::shared_ptr<Linear> fc;
//     Block(Rng& rng) : Module("Block") { fc = register_module("fc", std::make_shared<Linear>(rng, 4, 4)); }
//     Tensor forward(const Tensor& x) override { return relu(fc->forward(x)); }
//   };
//
// Order: parameters()/named_parameters() list this module's own parameters in registration
// order, then each child's (recursively) in registration order — the order optimizers and
// checkpoints use. freeze() turns requires_grad off for the weights only: gradients still flow
// through the module to its inputs.
#pragma once
#include <cstdint>
#include <deque>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "core/rng.h"
#include "core/tensor.h"

namespace mf {

struct NamedTensor {
  std::string name;  // hierarchical, "encoder.0.weight"
  Tensor tensor;     // shares the module's storage
};

class Module {
 public:
  explicit Module(std::string type_name = "Module") : type_name_(std::move(type_name)) {}
  virtual ~Module() = default;
  Module(const Module&) = delete;
  Module& operator=(const Module&) = delete;

  // y = f(x). The base throws (modules with other signatures, e.g. Embedding, do not override it).
  virtual Tensor forward(const Tensor& x);

  // --- registry (names: non-empty, no '.', unique within this module) ---
  // Registers a trainable leaf (sets requires_grad unless the module is frozen); returns it.
  Tensor register_parameter(const std::string& name, Tensor value);
  // Registers a non-trainable tensor that belongs to the module's state (saved in checkpoints).
  Tensor register_buffer(const std::string& name, Tensor value);
  // Registers a child module; it takes this module's train/eval mode. Returns the child.
  template <class M>
  std::shared_ptr<M> register_module(const std::string& name, std::shared_ptr<M> child) {
    add_child(name, child);
    return child;
  }

  // Registers a random stream the module draws from while running (e.g. Dropout's masks); its
  // state is part of the module state (checkpoints save and restore it). Returns a reference
  // that stays valid for the module's lifetime.
  Rng& register_rng(const std::string& name, Rng rng);

  // --- queries ---
  std::vector<NamedTensor> named_parameters() const;  // registration order, recursive
  std::vector<Tensor> parameters() const;
  std::vector<NamedTensor> named_buffers() const;
  std::vector<std::pair<std::string, std::shared_ptr<Module>>> named_children() const;  // direct only
  // Random streams by hierarchical name (registration order, recursive): values, and pointers
  // for restoring them.
  std::vector<std::pair<std::string, Rng>> named_rng_states() const;
  std::vector<std::pair<std::string, Rng*>> named_rngs();
  // Parameter or buffer by hierarchical name; throws std::out_of_range naming it when absent.
  Tensor parameter(const std::string& name) const;
  Tensor buffer(const std::string& name) const;
  // Elements in all parameters (trainable_only: only those that require grad now).
  int64_t num_parameters(bool trainable_only = false) const;

  // --- modes ---
  void train(bool on = true);  // recursive
  void eval() { train(false); }
  bool is_training() const { return training_; }
  // Weights stop requiring grad (recursive); inputs keep their gradient paths.
  void freeze();
  void unfreeze();
  bool is_frozen() const { return frozen_; }
  // Sets every parameter's accumulated gradient to zero (buffers that exist stay allocated).
  void zero_grad();

  const std::string& type_name() const { return type_name_; }
  // Hierarchical prefix of this module inside its root ("" for a root, "encoder.0." below it).
  const std::string& prefix() const { return prefix_; }

 protected:
  // Called by train(); layers with mode-dependent state may override (call the base).
  virtual void on_mode_change() {}

 private:
  struct Slot {
    std::string name;  // local
    Tensor tensor;
  };
  void add_child(const std::string& name, std::shared_ptr<Module> child);
  void check_new_name(const std::string& name, const char* what) const;
  void set_prefix(const std::string& prefix);  // renames this subtree (tensor names for errors)
  void collect(std::vector<NamedTensor>& out, bool buffers) const;
  void collect_rngs(std::vector<std::pair<std::string, Rng*>>& out, const std::string& root_prefix);

  std::string type_name_;
  std::string prefix_;
  Module* parent_ = nullptr;
  bool training_ = true;
  bool frozen_ = false;
  std::vector<Slot> params_;
  std::vector<Slot> buffers_;
  std::deque<std::pair<std::string, Rng>> rngs_;  // deque: references stay valid
  std::vector<std::pair<std::string, std::shared_ptr<Module>>> children_;
};

// A process-lifetime copy of `s` (for TensorImpl::name, which is a const char*).
const char* intern_name(const std::string& s);

}  // namespace mf
