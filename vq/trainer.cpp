// The tokenizer trainer (see trainer.h).
#include "vq/trainer.h"

#include <chrono>
#include <cmath>
#include <fstream>
#include <stdexcept>

#include "core/autograd.h"
#include "core/error.h"
#include "core/ops/elementwise.h"
#include "core/ops/loss.h"
#include "core/ops/nn.h"
#include "core/precision.h"
#include "nn/checkpoint.h"
#include "nn/optim.h"
#include "nn/schedule.h"
#include "nn/training_utils.h"

namespace mf::vq {

namespace {

// The channels [offset, offset + count) of x [N, D, T] as a tensor with its grad path.
Tensor channel_slice(const Tensor& x, int64_t offset, int64_t count) {
  const int64_t D = x.size(1);
  if (offset == 0 && count == D) return x;
  std::vector<int64_t> sizes;
  int piece = 0;
  if (offset > 0) {
    sizes.push_back(offset);
    piece = 1;
  }
  sizes.push_back(count);
  if (offset + count < D) sizes.push_back(D - offset - count);
  return split(x, sizes, 1)[piece];
}

// The second time difference x[t+1] - 2 x[t] + x[t-1] of x [N, D, W]: [N, D, W - 2], with its grad path.
Tensor second_time_difference(const Tensor& x) {
  const int64_t W = x.size(2);
  const Tensor before = split(x, {W - 2, 2}, 2)[0], middle = split(x, {1, W - 2, 1}, 2)[1], after = split(x, {2, W - 2}, 2)[1];
  return add(sub(after, mul_scalar(middle, 2.0f)), before);
}

// Windows rows[i] of src [N, D, W] into dst [B, D, W].
void gather_windows(Tensor& dst, const Tensor& src, const std::vector<int64_t>& rows) {
  const int64_t stride = src.size(1) * src.size(2);
  for (size_t i = 0; i < rows.size(); ++i)
    std::copy(src.data() + rows[i] * stride, src.data() + (rows[i] + 1) * stride, dst.data() + i * stride);
}

void check_data(const VqTrainData& data, const VqArch& arch, int64_t window) {
  auto check = [&](const Tensor& t, const char* what) {
    if (t.ndim() != 3 || t.size(1) != arch.input_dim || t.size(2) != window)
      throw std::invalid_argument(std::string("train_vq: ") + what + " windows must be [N, " +
                                  std::to_string(arch.input_dim) + ", " + std::to_string(window) + "], found " +
                                  t.shape().str());
  };
  check(data.train, "training");
  if (data.train.size(0) < 1) throw std::invalid_argument("train_vq: no training windows");
  if (data.eval.defined()) check(data.eval, "held-out");
  if (data.position_offset < 0 || data.position_count < 0 || data.position_offset + data.position_count > arch.input_dim ||
      data.position_count % 3 || static_cast<int64_t>(data.position_std.size()) != data.position_count)
    throw std::invalid_argument("train_vq: joint-position channels [" + std::to_string(data.position_offset) + ", +" +
                                std::to_string(data.position_count) + ") with " +
                                std::to_string(data.position_std.size()) + " stds do not fit D = " +
                                std::to_string(arch.input_dim));
}

}  // namespace

VqLoss vq_loss(const VqForward& fwd, const Tensor& target, const VqTrainOptions& o, int64_t position_offset,
               int64_t position_count) {
  VqLoss l;
  Tensor recon = smooth_l1_loss(fwd.reconstruction, target, 1.0f);
  Tensor total = add(recon, mul_scalar(fwd.q.commit_loss, static_cast<float>(o.commit_beta)));
  l.recon = recon.item();
  l.commit = fwd.q.commit_loss.item();
  if (position_count > 0 && o.position_loss_weight > 0) {
    Tensor pos = smooth_l1_loss(channel_slice(fwd.reconstruction, position_offset, position_count),
                                channel_slice(target, position_offset, position_count), 1.0f);
    l.position = pos.item();
    total = add(total, mul_scalar(pos, static_cast<float>(o.position_loss_weight)));
  }
  if (o.acceleration_loss_weight > 0 && target.size(2) >= 3) {
    Tensor acc = smooth_l1_loss(second_time_difference(fwd.reconstruction), second_time_difference(target), 1.0f);
    l.acceleration = acc.item();
    total = add(total, mul_scalar(acc, static_cast<float>(o.acceleration_loss_weight)));
  }
  l.total = total;
  return l;
}

PositionErrorSum position_error_sum(const Tensor& y_in, const Tensor& x_in, const VqTrainData& layout) {
  if (y_in.ndim() != 3 || y_in.shape() != x_in.shape())
    throw_shape_error("position_error_sum", "y and x [N, D, W] of one shape " + x_in.shape().str(), y_in.shape());
  const Tensor y = y_in.contiguous(), x = x_in.contiguous();
  const int64_t N = x.size(0), D = x.size(1), W = x.size(2), off = layout.position_offset;
  const int64_t bodies = layout.position_count / 3;
  PositionErrorSum e;
  for (int64_t n = 0; n < N; ++n)
    for (int64_t t = 0; t < W; ++t)
      for (int64_t b = 0; b < bodies; ++b) {
        double sq = 0;
        for (int64_t a = 0; a < 3; ++a) {
          const int64_t c = off + 3 * b + a;
          const double d = (double(y.data()[(n * D + c) * W + t]) - double(x.data()[(n * D + c) * W + t])) *
                           layout.position_std[3 * b + a];
          sq += d * d;
        }
        e.sum_m += std::sqrt(sq);
        ++e.terms;
      }
  return e;
}

VqEvalResult evaluate_vq(VqVae& model, const Tensor& windows, const VqTrainData& layout, int64_t batch) {
  VqEvalResult r;
  const bool was_training = model.is_training();
  model.eval();
  NoGradGuard ng;
  const int64_t M = windows.size(0), K = model.arch.nb_code;
  std::vector<double> hist(K, 0.0);
  double err_sum = 0, loss_sum = 0;
  int64_t err_terms = 0;
  for (int64_t s = 0; s < M; s += batch) {
    const int64_t B = std::min(batch, M - s);
    Tensor x = windows.narrow0(s, B).contiguous();
    IndexTensor codes = model.encode(x);
    Tensor y = model.decode(codes);
    for (int64_t i = 0; i < codes.numel(); ++i) hist[codes.data()[i]] += 1;
    loss_sum += smooth_l1_loss(y, x, 1.0f).item() * static_cast<double>(B);
    const PositionErrorSum e = position_error_sum(y, x, layout);
    err_sum += e.sum_m;
    err_terms += e.terms;
  }
  r.windows = M;
  r.mpjpe_mm = err_terms ? 1000.0 * err_sum / err_terms : 0.0;
  r.recon_loss = M ? loss_sum / M : 0.0;
  double total = 0, h = 0;
  for (double c : hist) total += c, r.codes_used += c > 0;
  for (double c : hist)
    if (c > 0) h -= c / total * std::log(c / total);
  r.perplexity = total > 0 ? std::exp(h) : 0;
  r.usage = static_cast<double>(r.codes_used) / K;
  model.train(was_training);
  return r;
}

nlohmann::json vq_checkpoint_config(const VqConfig& cfg, const nlohmann::json& identity) {
  return {{"kind", "vq-tokenizer"}, {"config_name", cfg.name}, {"arch", cfg.arch.to_json()},
          {"train", cfg.train.to_json()}, {"identity", identity}};
}

namespace {

// One step's loss parts summed over this rank's shards: total, recon, commit, position, acceleration.
struct ShardLossSums {
  double v[5] = {0, 0, 0, 0, 0};
};

}  // namespace

VqTrainResult train_vq(const VqConfig& cfg, const VqTrainData& data, const VqRunOptions& opt) {
  const VqTrainOptions& o = cfg.train;
  check_data(data, cfg.arch, o.window);
  Communicator& comm = opt.comm ? *opt.comm : local_communicator();
  DataParallelPlan plan;
  plan.ranks = comm.size();
  plan.rank = comm.rank();
  plan.accumulate = opt.accumulate;
  const int64_t shard_rows = plan.shard_rows(o.batch, "train_vq");
  const int64_t S = plan.shards();
  const bool root = comm.is_root();
  std::FILE* progress_out = root ? opt.progress_out : nullptr;
  // train.precision: the conv1d GEMMs in bf16 for the whole run (training steps and the held-out
  // evaluation); fp32 where the CPU has no AVX512_BF16. Restored when the run returns.
  const Precision precision = effective_precision(parse_precision(o.precision.c_str()));
  const PrecisionScope precision_scope(precision);
  if (progress_out && o.precision != precision_name(precision))
    std::fprintf(progress_out, "train-vq: train.precision %s asked for, but this CPU or kernel set has no AVX512_BF16: "
                               "running fp32\n", o.precision.c_str());
  RunDir run(opt.run_dir, root);
  const nlohmann::json ckpt_config = vq_checkpoint_config(cfg, opt.identity);

  auto model = std::make_shared<VqVae>(cfg.arch, o.seed);
  model->quantizer->mu = o.ema_mu;
  model->quantizer->defer_update = S > 1;
  model->train();
  AdamWOptions ao;
  ao.lr = o.lr;
  ao.beta1 = o.beta1;
  ao.beta2 = o.beta2;
  ao.weight_decay = o.weight_decay;
  const std::vector<NamedTensor> params = model->named_parameters();
  const std::vector<Tensor> param_tensors = model->parameters();
  AdamW optimizer(params, ao);
  WarmupMultiStep schedule;
  schedule.base_lr = o.lr;
  schedule.warmup_steps = o.warmup;
  schedule.milestones = o.milestones;
  schedule.gamma = o.gamma;
  schedule.milestones_from_warmup_end = true;
  schedule.validate();
  Rng data_rng(o.seed, 2);

  int64_t step = 0;
  if (opt.resume) {
    if (auto path = run.find_resume_checkpoint()) {
      Checkpoint ck = load_checkpoint(*path);
      check_config(ck.config, ckpt_config, *path);
      check_saved_precision(ck.config, o.precision, *path);
      load_module_state(ck, *model);
      load_optimizer_state(ck, optimizer);
      data_rng = ck.rng("data");
      step = ck.step;
      if (progress_out) std::fprintf(progress_out, "train-vq: resuming from %s at step %lld\n", path->c_str(),
                                     static_cast<long long>(step));
    } else if (progress_out) {
      std::fprintf(progress_out, "train-vq: --resume: no checkpoint in %s, starting fresh\n", run.path().c_str());
    }
  }
  if (S > 1) check_same_resume_step(comm, step, "train_vq", run.path());
  if (root) {
    std::ofstream cj(run.config_json());
    cj << cfg.document.dump(2) << "\n";
  }
  const int64_t total = o.iterations;
  const int64_t end = opt.stop_after >= 0 ? std::min(total, opt.stop_after) : total;
  std::unique_ptr<CsvLog> log;
  const bool log_acceleration = o.acceleration_loss_weight > 0;  // the column only when the term is on
  if (root) {
    std::vector<std::string> columns{"step", "lr", "loss", "recon", "commit", "position"};
    if (log_acceleration) columns.push_back("acceleration");
    columns.insert(columns.end(), {"perplexity", "codes_used", "grad_norm"});
    log = std::make_unique<CsvLog>(run.log_csv(), columns, opt.resume ? step : -1);
  }
  ProgressOptions po;
  po.print_every = o.log_every;
  std::unique_ptr<ProgressPrinter> progress;
  if (progress_out) progress = std::make_unique<ProgressPrinter>(total, progress_out, po);
  if (progress) progress->start(step);

  auto save = [&](int64_t s) {
    if (!root) return;
    Checkpoint ck = make_checkpoint(*model, &optimizer, ckpt_config, s);
    ck.add_rng("data", data_rng);
    save_checkpoint(run.checkpoint(s), ck);
    save_checkpoint(run.latest_checkpoint(), ck);
  };

  VqTrainResult res;
  const int64_t N = data.train.size(0), B = o.batch;
  std::vector<int64_t> rows(B);
  // data-parallel scratch, sized once: this rank's and the global batch's encoder rows and codes
  const int64_t Tq = o.window / cfg.arch.downsample_factor(), C = cfg.arch.code_dim, K = cfg.arch.nb_code;
  const int64_t local_rows = plan.accumulate * shard_rows * Tq, global_rows = B * Tq;
  std::unique_ptr<GradientAccumulator> grads;
  std::vector<float> x_local, x_global, batch_count;
  std::vector<int32_t> idx_local, idx_global;
  if (S > 1) {
    grads = std::make_unique<GradientAccumulator>(params);
    x_local.resize(local_rows * C);
    x_global.resize(global_rows * C);
    idx_local.resize(local_rows);
    idx_global.resize(global_rows);
    batch_count.resize(K);
  }
  const auto t0 = std::chrono::steady_clock::now();
  for (; step < end; ++step) {
    const int64_t s1 = step + 1;
    comm.set_step(s1);
    optimizer.set_lr(schedule.lr(step));
    for (int64_t i = 0; i < B; ++i) rows[i] = static_cast<int64_t>(data_rng.below(static_cast<uint64_t>(N)));
    Tensor batch = Tensor::empty({B, cfg.arch.input_dim, o.window});
    gather_windows(batch, data.train, rows);
    if (opt.before_step) opt.before_step(s1, *model, batch);
    check_finite(batch, "input batch", s1);

    double gnorm = 0, perplexity = 0;
    int64_t codes_used = 0;
    ShardLossSums ls;
    if (S == 1) {  // the plain step
      VqForward fwd;
      fwd.latent = model->encoder->forward(batch);
      check_finite(fwd.latent, "encoder output z", s1);  // before the quantizer's EMA sees it
      fwd.q = model->quantizer->quantize(fwd.latent);
      fwd.reconstruction = model->decoder->forward(fwd.q.quantized);
      check_finite(fwd.reconstruction, "decoder output", s1);
      VqLoss loss = vq_loss(fwd, batch, o, data.position_offset, data.position_count);
      check_finite(loss.total.item(), "loss", s1);

      optimizer.zero_grad();
      backward(loss.total);
      check_finite_gradients(params, s1);
      gnorm = o.grad_clip > 0 ? clip_grad_norm(params, o.grad_clip) : grad_norm(param_tensors);
      optimizer.step();
      ls.v[0] = loss.total.item();
      ls.v[1] = loss.recon;
      ls.v[2] = loss.commit;
      ls.v[3] = loss.position;
      ls.v[4] = loss.acceleration;
      perplexity = fwd.q.perplexity;
      codes_used = fwd.q.codes_used;
    } else {  // shards: this rank's micro-batches, then one reduction (trainer.h)
      auto shard = [&](int64_t m) { return batch.narrow0((plan.first_shard() + m) * shard_rows, shard_rows).contiguous(); };
      if (!model->quantizer->initialised()) {  // init_codebook from the global batch's encoder rows
        NoGradGuard ng;
        for (int64_t m = 0; m < plan.accumulate; ++m) {
          Tensor z = model->encoder->forward(shard(m));
          check_finite(z, "encoder output z", s1);
          Tensor zr = z.transpose_last2().contiguous();  // [b, T', C]
          std::copy(zr.data(), zr.data() + shard_rows * Tq * C, x_local.data() + m * shard_rows * Tq * C);
        }
        comm.allgather(x_local.data(), local_rows * C, x_global.data());
        model->quantizer->init_codebook(x_global.data(), global_rows);
      }
      optimizer.zero_grad();
      for (int64_t m = 0; m < plan.accumulate; ++m) {
        Tensor x = shard(m);
        VqForward fwd;
        fwd.latent = model->encoder->forward(x);
        check_finite(fwd.latent, "encoder output z", s1);
        fwd.q = model->quantizer->quantize(fwd.latent);
        fwd.reconstruction = model->decoder->forward(fwd.q.quantized);
        check_finite(fwd.reconstruction, "decoder output", s1);
        VqLoss loss = vq_loss(fwd, x, o, data.position_offset, data.position_count);
        check_finite(loss.total.item(), "loss", s1);
        backward(loss.total);
        grads->add_micro_batch(m);
        const int64_t n = shard_rows * Tq;
        std::copy(fwd.q.rows.data(), fwd.q.rows.data() + n * C, x_local.data() + m * n * C);
        std::copy(fwd.q.codes.data(), fwd.q.codes.data() + n, idx_local.data() + m * n);
        const double parts[5] = {loss.total.item(), loss.recon, loss.commit, loss.position, loss.acceleration};
        for (int j = 0; j < 5; ++j) ls.v[j] = m == 0 ? parts[j] : ls.v[j] + parts[j];
      }
      // the quantizer's EMA-reset update on the global batch, identically on every rank
      comm.allgather(x_local.data(), local_rows * C, x_global.data());
      comm.allgather(idx_local.data(), local_rows, idx_global.data());
      model->quantizer->ema_update(x_global.data(), idx_global.data(), global_rows, batch_count.data());
      perplexity = code_perplexity(batch_count.data(), K);
      for (int64_t k = 0; k < K; ++k) codes_used += batch_count[k] > 0;
      comm.allreduce_sum(ls.v, 5);
      for (double& v : ls.v) v /= static_cast<double>(S);
      grads->finish(comm, S);
      check_finite_gradients(params, s1);
      gnorm = o.grad_clip > 0 ? clip_grad_norm(params, o.grad_clip) : grad_norm(param_tensors);
      optimizer.step();
    }

    res.last_loss = ls.v[0];
    res.last_recon = ls.v[1];
    res.last_commit = ls.v[2];
    res.last_position = ls.v[3];
    res.last_acceleration = ls.v[4];
    res.last_perplexity = perplexity;
    res.last_codes_used = codes_used;
    if (log && (s1 % o.log_every == 0 || s1 == end)) {
      std::vector<double> row{double(s1), optimizer.lr(), res.last_loss, res.last_recon, res.last_commit, res.last_position};
      if (log_acceleration) row.push_back(res.last_acceleration);
      row.insert(row.end(), {perplexity, double(codes_used), gnorm});
      log->write_row(row);
    }
    if (progress || (root && opt.on_progress)) {
      NamedValues fields{
          {"loss", res.last_loss}, {"rec", res.last_recon}, {"commit", res.last_commit}, {"pos", res.last_position}};
      if (log_acceleration) fields.push_back({"acc", res.last_acceleration});
      fields.insert(fields.end(), {{"ppl", perplexity}, {"used", double(codes_used)}});
      if (progress) progress->update(s1, fields);
      if (root && opt.on_progress) opt.on_progress(s1, total, fields);
    }
    if (s1 % o.checkpoint_every == 0 && s1 != end) save(s1);
  }
  if (progress) progress->finish();
  res.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  res.steps = step;
  save(step);
  if (S > 1) comm.barrier();  // the last checkpoint is on disk before any rank returns
  if (opt.evaluate && step == total && root) {
    const bool held_out = data.eval.defined() && data.eval.size(0) > 0;
    res.eval = evaluate_vq(*model, held_out ? data.eval : data.train, data);
    res.eval.held_out = held_out;
  }
  res.model = model;
  return res;
}

}  // namespace mf::vq
