// Module registry: names, recursion over children, modes (see module.h).
#include "nn/module.h"

#include <mutex>
#include <stdexcept>
#include <unordered_set>

namespace mf {

const char* intern_name(const std::string& s) {
  // Never freed: tensors may outlive the module that named them, and the set stays small
  // (one entry per distinct parameter name).
  static std::mutex* mutex = new std::mutex();
  static auto* names = new std::unordered_set<std::string>();
  std::lock_guard<std::mutex> lock(*mutex);
  return names->insert(s).first->c_str();
}

Tensor Module::forward(const Tensor&) {
  throw std::logic_error(type_name_ + "::forward(Tensor): this module has no single-tensor forward");
}

void Module::check_new_name(const std::string& name, const char* what) const {
  const std::string where = type_name_ + (prefix_.empty() ? "" : " '" + prefix_.substr(0, prefix_.size() - 1) + "'");
  if (name.empty()) throw std::invalid_argument(where + ": register_" + what + ": empty name");
  if (name.find('.') != std::string::npos)
    throw std::invalid_argument(where + ": register_" + what + ": name '" + name + "' contains '.'");
  for (const auto& s : params_)
    if (s.name == name) throw std::invalid_argument(where + ": register_" + what + ": '" + name + "' is already a parameter");
  for (const auto& s : buffers_)
    if (s.name == name) throw std::invalid_argument(where + ": register_" + what + ": '" + name + "' is already a buffer");
  for (const auto& c : children_)
    if (c.first == name) throw std::invalid_argument(where + ": register_" + what + ": '" + name + "' is already a child module");
  for (const auto& r : rngs_)
    if (r.first == name) throw std::invalid_argument(where + ": register_" + what + ": '" + name + "' is already a random stream");
}

Rng& Module::register_rng(const std::string& name, Rng rng) {
  check_new_name(name, "rng");
  rngs_.emplace_back(name, rng);
  return rngs_.back().second;
}

void Module::collect_rngs(std::vector<std::pair<std::string, Rng*>>& out, const std::string& root_prefix) {
  for (auto& r : rngs_) out.emplace_back((prefix_ + r.first).substr(root_prefix.size()), &r.second);
  for (auto& c : children_) c.second->collect_rngs(out, root_prefix);
}

std::vector<std::pair<std::string, Rng*>> Module::named_rngs() {
  std::vector<std::pair<std::string, Rng*>> out;
  collect_rngs(out, prefix_);
  return out;
}

std::vector<std::pair<std::string, Rng>> Module::named_rng_states() const {
  std::vector<std::pair<std::string, Rng*>> ptrs;
  const_cast<Module*>(this)->collect_rngs(ptrs, prefix_);  // read only
  std::vector<std::pair<std::string, Rng>> out;
  for (auto& [name, rng] : ptrs) out.emplace_back(name, *rng);
  return out;
}

Tensor Module::register_parameter(const std::string& name, Tensor value) {
  check_new_name(name, "parameter");
  if (!value.defined()) throw std::invalid_argument(type_name_ + ": register_parameter: '" + name + "' is undefined");
  if (value.grad_fn()) throw std::invalid_argument(type_name_ + ": register_parameter: '" + name + "' is not a leaf (detach it first)");
  if (!value.is_contiguous()) throw_shape_error("Module::register_parameter", "'" + name + "' must be contiguous", value.shape());
  value.set_requires_grad(!frozen_);
  value.set_name(intern_name(prefix_ + name));
  params_.push_back({name, value});
  return value;
}

Tensor Module::register_buffer(const std::string& name, Tensor value) {
  check_new_name(name, "buffer");
  if (!value.defined()) throw std::invalid_argument(type_name_ + ": register_buffer: '" + name + "' is undefined");
  if (!value.is_contiguous()) throw_shape_error("Module::register_buffer", "'" + name + "' must be contiguous", value.shape());
  value = value.detach();
  value.set_name(intern_name(prefix_ + name));
  buffers_.push_back({name, value});
  return value;
}

void Module::add_child(const std::string& name, std::shared_ptr<Module> child) {
  check_new_name(name, "module");
  if (!child) throw std::invalid_argument(type_name_ + ": register_module: '" + name + "' is null");
  if (child->parent_)
    throw std::invalid_argument(type_name_ + ": register_module: '" + name + "' (" + child->type_name_ +
                                ") is already registered as '" +
                                child->prefix_.substr(0, child->prefix_.size() - 1) + "'");
  for (const Module* m = this; m; m = m->parent_)
    if (m == child.get()) throw std::invalid_argument(type_name_ + ": register_module: '" + name + "' would make a cycle");
  child->parent_ = this;
  child->set_prefix(prefix_ + name + ".");
  child->train(training_);
  children_.emplace_back(name, std::move(child));
}

void Module::set_prefix(const std::string& prefix) {
  prefix_ = prefix;
  for (auto& s : params_) s.tensor.set_name(intern_name(prefix_ + s.name));
  for (auto& s : buffers_) s.tensor.set_name(intern_name(prefix_ + s.name));
  for (auto& c : children_) c.second->set_prefix(prefix_ + c.first + ".");
}

void Module::collect(std::vector<NamedTensor>& out, bool buffers) const {
  // Names are relative to the module collect() was first called on: strip the root's prefix.
  for (const auto& s : buffers ? buffers_ : params_) out.push_back({prefix_ + s.name, s.tensor});
  for (const auto& c : children_) c.second->collect(out, buffers);
}

namespace {
std::vector<NamedTensor> strip_prefix(std::vector<NamedTensor> v, const std::string& prefix) {
  if (!prefix.empty())
    for (auto& nt : v) nt.name.erase(0, prefix.size());
  return v;
}
}  // namespace

std::vector<NamedTensor> Module::named_parameters() const {
  std::vector<NamedTensor> out;
  collect(out, false);
  return strip_prefix(std::move(out), prefix_);
}

std::vector<Tensor> Module::parameters() const {
  std::vector<Tensor> out;
  for (auto& nt : named_parameters()) out.push_back(nt.tensor);
  return out;
}

std::vector<NamedTensor> Module::named_buffers() const {
  std::vector<NamedTensor> out;
  collect(out, true);
  return strip_prefix(std::move(out), prefix_);
}

std::vector<std::pair<std::string, std::shared_ptr<Module>>> Module::named_children() const { return children_; }

Tensor Module::parameter(const std::string& name) const {
  for (auto& nt : named_parameters())
    if (nt.name == name) return nt.tensor;
  throw std::out_of_range(type_name_ + ": no parameter '" + name + "'");
}

Tensor Module::buffer(const std::string& name) const {
  for (auto& nt : named_buffers())
    if (nt.name == name) return nt.tensor;
  throw std::out_of_range(type_name_ + ": no buffer '" + name + "'");
}

int64_t Module::num_parameters(bool trainable_only) const {
  int64_t n = 0;
  for (auto& nt : named_parameters())
    if (!trainable_only || nt.tensor.requires_grad()) n += nt.tensor.numel();
  return n;
}

void Module::train(bool on) {
  training_ = on;
  on_mode_change();
  for (auto& c : children_) c.second->train(on);
}

void Module::freeze() {
  frozen_ = true;
  for (auto& s : params_) s.tensor.set_requires_grad(false);
  for (auto& c : children_) c.second->freeze();
}

void Module::unfreeze() {
  frozen_ = false;
  for (auto& s : params_) s.tensor.set_requires_grad(true);
  for (auto& c : children_) c.second->unfreeze();
}

void Module::zero_grad() {
  for (auto& s : params_) s.tensor.zero_grad();
  for (auto& c : children_) c.second->zero_grad();
}

}  // namespace mf
