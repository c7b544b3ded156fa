// The plain flow step's update (see train_step.h).
#include "flow/train_step.h"

#include "core/autograd.h"
#include "nn/training_utils.h"

namespace mf::flow {

void apply_flow_update(const Tensor& loss, AdamW& optimizer, const std::vector<NamedTensor>& params,
                       double grad_clip, int64_t step, FlowStepStats& st) {
  st.loss = loss.item();
  check_finite(st.loss, "loss", step + 1);
  optimizer.zero_grad();
  {
    const prof::Scope timed("backward");  // core/profile.h (off: nothing)
    backward(loss);
  }
  {
    const prof::Scope timed("gradient check + clip");
    check_finite_gradients(params, step + 1);
    st.grad_norm = clip_grad_norm(params, grad_clip);  // grad_clip 0: the norm alone, nothing scaled
  }
  const prof::Scope timed("optimizer (AdamW)");
  optimizer.step();
}

}  // namespace mf::flow
