// `cotrain bench learner`: PPO update throughput (samples per second per epoch) of the project's
// AgentLearner::Train against the same update written as a bare LibTorch loop (torch::nn::Sequential
// + torch::optim::Adam), same binary, same batch, one thread.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <memory>

#include "actor/sampler.h"
#include "learner/ppo.h"
#include "common/nn/compute_threads.h"
#include "tools/commands.h"

namespace cotrain {

namespace {

struct BenchLearnerOptions {
  int minibatch = 128;
  int epochs = 10;
  int envs = 64;
  int length = 64;
  int repeats = 3;
  uint64_t seed = 0;
};

torch::nn::Sequential BareMlp(int in, int h, int out) {
  return torch::nn::Sequential(torch::nn::Linear(in, h), torch::nn::Tanh(), torch::nn::Linear(h, h),
                               torch::nn::Tanh(), torch::nn::Linear(h, out));
}

// The same PPO update on the same packed batch, written plainly.
double BareLoop(const torch::Tensor& packed, int d, int h, const PpoConfig& ppo, double kl_coeff,
                int epochs, int mb, Rng& rng) {
  torch::nn::Sequential pi = BareMlp(d, h, 2), vf = BareMlp(d, h, 1);
  std::vector<torch::Tensor> params = pi->parameters();
  for (auto& p : vf->parameters()) params.push_back(p);
  torch::optim::Adam opt(params, torch::optim::AdamOptions(ppo.lr).eps(ppo.adam_eps));
  const int64_t n = packed.size(0), num_mb = n / mb;
  torch::Tensor perm = torch::arange(n, torch::kInt64);
  int64_t* pp = perm.data_ptr<int64_t>();
  const auto start = std::chrono::steady_clock::now();
  for (int e = 0; e < epochs; ++e) {
    for (int64_t i = n - 1; i > 0; --i) std::swap(pp[i], pp[rng.NextU64() % (i + 1)]);
    for (int64_t b = 0; b < num_mb; ++b) {
      const torch::Tensor rows = packed.index_select(0, perm.narrow(0, b * mb, mb));
      const torch::Tensor obs = rows.narrow(1, 0, d);
      const torch::Tensor out = pi->forward(obs);
      const torch::Tensor mean = out.narrow(1, 0, 1), log_std = out.narrow(1, 1, 1);
      const torch::Tensor value = vf->forward(obs);
      const torch::Tensor act = rows.narrow(1, d, 1), old_logp = rows.narrow(1, d + 1, 1),
                          old_mean = rows.narrow(1, d + 2, 1), old_ls = rows.narrow(1, d + 3, 1),
                          adv = rows.narrow(1, d + 4, 1), vt = rows.narrow(1, d + 5, 1);
      const torch::Tensor z = (act - mean) * torch::exp(-log_std);
      const torch::Tensor logp = -0.5 * z * z - log_std - kHalfLog2Pi;
      const torch::Tensor ratio = torch::exp(logp - old_logp);
      const torch::Tensor surr = torch::min(
          adv * ratio, adv * torch::clamp(ratio, 1.0 - ppo.clip_param, 1.0 + ppo.clip_param));
      const torch::Tensor dm = old_mean - mean;
      const torch::Tensor kl =
          (log_std - old_ls + (torch::exp(2.0 * old_ls) + dm * dm) * (0.5 * torch::exp(-2.0 * log_std)) - 0.5)
              .mean();
      const torch::Tensor err = value - vt;
      const torch::Tensor vf_loss = torch::clamp_max(err * err, ppo.vf_clip_param).mean();
      const torch::Tensor ent = (log_std + (0.5 + kHalfLog2Pi)).mean();
      const torch::Tensor total = ppo.vf_loss_coeff * vf_loss - surr.mean() + kl_coeff * kl;
      opt.zero_grad();
      total.backward();
      // The statistics the project reports, read the same way.
      volatile double sink = surr.mean().item<double>() + kl.item<double>() +
                             vf_loss.item<double>() + ent.item<double>();
      (void)sink;
      opt.step();
    }
  }
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
}

int RunBenchLearner(const BenchLearnerOptions& o) {
  ConfigureComputeThreads(1);
  std::printf("bench learner: PPO update of the observer (obs dim %d), batch %d x %d = %d samples, "
              "minibatch %d, %d epochs, one thread, best of %d\n",
              kObserverObsDim, o.envs, o.length, o.envs * o.length, o.minibatch, o.epochs, o.repeats);
  std::printf("| model | project samples/s | bare loop samples/s | ratio |\n");
  std::printf("|---|---|---|---|\n");
  for (int h : {64, 256}) {
    Config cfg;
    cfg.model.hidden = {h, h};
    cfg.model.vf_hidden = {h, h};
    cfg.ppo.sgd_minibatch_size = o.minibatch;
    cfg.ppo.num_sgd_iter = o.epochs;
    cfg.ppo.train_batch_size = o.envs * o.length;
    cfg.train.fragment_length = o.length;
    Sampler sampler(cfg, o.envs, o.seed);
    Fragment frag;
    sampler.Sample(&frag);
    const int64_t n = static_cast<int64_t>(o.envs) * o.length;
    const int64_t used = (n / o.minibatch) * o.minibatch;
    double best_project = 1e30, best_bare = 1e30;
    for (int r = 0; r < o.repeats; ++r) {
      AgentLearner learner(AgentId::kObserver, cfg);
      Rng rng(o.seed + r);
      const auto t0 = std::chrono::steady_clock::now();
      learner.Train({&frag.agents[0]}, cfg.ppo.lr, rng);
      best_project = std::min(
          best_project, std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
      AgentLearner packer(AgentId::kObserver, cfg);
      const torch::Tensor packed = packer.PackBatch({&frag.agents[0]}, nullptr);
      Rng rng2(o.seed + r);
      best_bare = std::min(best_bare, BareLoop(packed, kObserverObsDim, h, cfg.ppo, cfg.ppo.kl_coeff,
                                               o.epochs, o.minibatch, rng2));
    }
    const double sp = static_cast<double>(used) * o.epochs / best_project;
    const double sb = static_cast<double>(used) * o.epochs / best_bare;
    std::printf("| %dx%d | %.0f | %.0f | %.2f |\n", h, h, sp, sb, sp / sb);
  }
  std::printf("(samples/s = samples per epoch x epochs / wall time, i.e. one epoch over N samples "
              "takes N / (samples/s) s; the project's time includes GAE, packing and statistics)\n");
  return 0;
}

}  // namespace

void AddBenchLearnerCommand(CLI::App& bench, int* exit_code) {
  auto o = std::make_shared<BenchLearnerOptions>();
  CLI::App* c = bench.add_subcommand("learner", "PPO update throughput, project vs bare LibTorch");
  c->add_option("--minibatch", o->minibatch, "minibatch size")->capture_default_str();
  c->add_option("--epochs", o->epochs, "epochs over the batch")->capture_default_str();
  c->add_option("--envs", o->envs, "env copies of the sampled batch")->capture_default_str();
  c->add_option("--length", o->length, "fragment length of the sampled batch")->capture_default_str();
  c->add_option("--repeats", o->repeats, "repetitions (best is reported)")->capture_default_str();
  c->add_option("--seed", o->seed, "seed")->capture_default_str();
  c->callback([o, exit_code] { *exit_code = RunBenchLearner(*o); });
}

}  // namespace cotrain
