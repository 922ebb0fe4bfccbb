// `cotrain bench learner`: the roofline of one agent's PPO minibatch update on one thread (and the
// same update with a second thread computing half of each minibatch, as in training). Per
// model size it measures, side by side in one run: this machine's GEMM peak (at::mm of the
// update's largest product, a micro-benchmark), the project's update (AgentLearner::
// UpdateMinibatch: hand-derived gradient, flat Adam), the project's autograd path
// (ppo.fused_update: false), the same loss as a bare LibTorch autograd loop (torch::nn::Sequential
// + torch::optim::Adam) and, when scripts/bench_learner.py and Debian's python3-torch are there,
// the same loop in Python PyTorch. Every figure is the best of --repeats; the ratios compare
// figures measured minutes apart at most, so they hold on a shared machine.
#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <thread>

#include "actor/sampler.h"
#include "common/nn/blas.h"
#include "common/nn/compute_threads.h"
#include "learner/ppo.h"
#include "tools/commands.h"

namespace cotrain {

namespace {

using Clock = std::chrono::steady_clock;

struct BenchLearnerOptions {
  int minibatch = 512;
  int updates = 200;  // minibatch updates per timed repeat
  int repeats = 5;
  std::string sizes = "64,256";
  std::string python = "scripts/bench_learner.py";  // "" = skip
  bool project_only = false;  // time only the project's update (for profilers)
  uint64_t seed = 0;
};

double Seconds(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double>(b - a).count();
}

// Multiply-adds x 2 of one minibatch update of an MLP with these layer widths (input first):
// forward, the weight gradients, and the input gradients of every layer but the first.
double MlpUpdateFlops(const std::vector<int>& widths, int batch) {
  double f = 0.0;
  for (size_t i = 0; i + 1 < widths.size(); ++i) {
    const double mac = static_cast<double>(batch) * widths[i] * widths[i + 1];
    f += 2.0 * mac * (i == 0 ? 2.0 : 3.0);
  }
  return f;
}

double UpdateFlops(const Config& cfg, int obs_dim, int batch) {
  std::vector<int> pi = {obs_dim}, vf = {CriticInputDim(AgentId::kObserver, cfg.model)};
  pi.insert(pi.end(), cfg.model.hidden.begin(), cfg.model.hidden.end());
  vf.insert(vf.end(), cfg.model.vf_hidden.begin(), cfg.model.vf_hidden.end());
  pi.push_back(cfg.model.free_log_std ? 1 : 2);
  vf.push_back(1);
  return MlpUpdateFlops(pi, batch) + MlpUpdateFlops(vf, batch);
}

// The fastest of `repeats` timings of `calls` calls of body(i), in seconds per call.
template <typename Body>
double BestSecondsPerCall(int repeats, int calls, Body&& body) {
  double best = 1e30;
  for (int r = 0; r < repeats; ++r) {
    const auto t0 = Clock::now();
    for (int i = 0; i < calls; ++i) body(i);
    best = std::min(best, Seconds(t0, Clock::now()) / calls);
  }
  return best;
}

// Best GFLOP/s of at::mm [m, k] x [k, n] on this thread.
double GemmGflops(int64_t m, int64_t k, int64_t n, int repeats) {
  torch::NoGradGuard ng;
  const torch::Tensor a = torch::randn({m, k}), b = torch::randn({k, n});
  torch::Tensor c = torch::empty({m, n});
  const int inner = std::max<int>(10, static_cast<int>(2e8 / (2.0 * m * k * n)));
  const double best = BestSecondsPerCall(repeats, inner, [&](int) { at::mm_out(c, a, b); });
  return 2.0 * m * k * n / best * 1e-9;
}

// Seconds per minibatch update of the project's learner (fused or autograd). With `helper` a
// second thread serves the learner's help slot, as the other agent's thread does in training
// once its own agent is done: it computes the second half of each minibatch.
double ProjectUpdate(const Config& cfg, const torch::Tensor& packed, int mb, int updates,
                     int repeats, bool helper = false) {
  AgentLearner learner(AgentId::kObserver, cfg);
  const int64_t n = packed.size(0);
  std::thread serve;
  if (helper) {
    learner.help_slot().Open();
    serve = std::thread([&] { learner.help_slot().Serve(); });
  }
  const double t = BestSecondsPerCall(repeats, updates, [&](int u) {
    const int64_t start = (static_cast<int64_t>(u) * mb) % (n - mb + 1);
    learner.UpdateMinibatch(packed.narrow(0, start, mb).contiguous(), 1e-5, nullptr);
  });
  if (helper) {
    learner.help_slot().Close();
    serve.join();
  }
  return t;
}

torch::nn::Sequential BareMlp(int in, const std::vector<int>& hidden, int out) {
  torch::nn::Sequential s;
  int prev = in;
  for (int h : hidden) {
    s->push_back(torch::nn::Linear(prev, h));
    s->push_back(torch::nn::Tanh());
    prev = h;
  }
  s->push_back(torch::nn::Linear(prev, out));
  return s;
}

// The same PPO loss written plainly with torch::nn and torch::optim, seconds per update.
double BareUpdate(const Config& cfg, const torch::Tensor& packed, int mb, int updates,
                  int repeats) {
  const PpoConfig& ppo = cfg.ppo;
  const int d = kObserverObsDim;
  torch::nn::Sequential pi = BareMlp(d, cfg.model.hidden, 2),
                        vf = BareMlp(d, cfg.model.vf_hidden, 1);
  std::vector<torch::Tensor> params = pi->parameters();
  for (auto& p : vf->parameters()) params.push_back(p);
  torch::optim::Adam opt(params, torch::optim::AdamOptions(1e-5).eps(ppo.adam_eps));
  const int64_t n = packed.size(0);
  return BestSecondsPerCall(repeats, updates, [&](int u) {
    const int64_t start = (static_cast<int64_t>(u) * mb) % (n - mb + 1);
    const torch::Tensor rows = packed.narrow(0, start, mb);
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
        (log_std - old_ls +
         (torch::exp(2.0 * old_ls) + dm * dm) * (0.5 * torch::exp(-2.0 * log_std)) - 0.5)
            .mean();
    const torch::Tensor err = value - vt;
    const torch::Tensor vf_loss = torch::clamp_max(err * err, ppo.vf_clip_param).mean();
    const torch::Tensor ent = (log_std + (0.5 + kHalfLog2Pi)).mean();
    const torch::Tensor total =
        ppo.vf_loss_coeff * vf_loss - surr.mean() + ppo.kl_coeff * kl - ppo.entropy_coeff * ent;
    opt.zero_grad();
    total.backward();
    // The statistics the project reports, read the same way.
    volatile double sink = surr.mean().item<double>() + kl.item<double>() + vf_loss.item<double>() +
                           ent.item<double>();
    (void)sink;
    opt.step();
  });
}

// Seconds per update of scripts/bench_learner.py for width h, or a negative number.
double PythonUpdate(const std::string& script, int h, int mb, int updates, int repeats) {
  if (script.empty() || !std::filesystem::exists(script)) return -1.0;
  const std::string cmd = "/usr/bin/python3 " + script + " --hidden " + std::to_string(h) +
                          " --minibatch " + std::to_string(mb) + " --updates " +
                          std::to_string(updates) + " --repeats " + std::to_string(repeats) +
                          " 2>/dev/null";
  std::FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return -1.0;
  double s = -1.0;
  if (std::fscanf(p, "seconds_per_update %lf", &s) != 1) s = -1.0;
  ::pclose(p);
  return s;
}

int RunBenchLearner(const BenchLearnerOptions& o) {
  ConfigureComputeThreads(1);
  std::vector<int> sizes;
  for (const std::string& s : SplitList(o.sizes)) {
    try {
      sizes.push_back(std::stoi(s));
    } catch (const std::exception&) {
      return CommandError("bench learner", "--sizes: '" + s + "' is not a width");
    }
    if (sizes.back() < 1 || sizes.back() > 4096) {
      return CommandError("bench learner", "--sizes: width " + s + " out of [1, 4096]");
    }
  }
  if (o.minibatch < 2 || o.updates < 1 || o.repeats < 1) {
    return CommandError("bench learner", "--minibatch >= 2, --updates and --repeats >= 1");
  }
  std::printf(
      "bench learner: one minibatch update of the observer's policy and value MLPs "
      "(tanh, obs dim %d), minibatch %d, one thread, best of %d x %d updates\n",
      kObserverObsDim, o.minibatch, o.repeats, o.updates);
  std::printf(
      "| model | MFLOP/update | GEMM peak GFLOP/s | project ms | GFLOP/s | %% of peak | "
      "project autograd ms | bare autograd ms | vs bare | python ms | vs python | "
      "project, 2 threads ms | 2 threads speed-up | project, BLAS products ms | "
      "small kernel speed-up |\n");
  std::printf("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (int h : sizes) {
    Config cfg;
    cfg.model.hidden = {h, h};
    cfg.model.vf_hidden = {h, h};
    cfg.ppo.sgd_minibatch_size = o.minibatch;
    cfg.train.fragment_length = 64;
    const int envs = std::max(8, (4 * o.minibatch + 63) / 64);
    Sampler sampler(cfg, envs, o.seed);
    Fragment frag;
    sampler.Sample(&frag);
    AgentLearner packer(AgentId::kObserver, cfg);
    const torch::Tensor packed = packer.PackBatch({&frag.agents[0]}, nullptr);
    const double flops = UpdateFlops(cfg, kObserverObsDim, o.minibatch);
    if (o.project_only) {
      const double t = ProjectUpdate(cfg, packed, o.minibatch, o.updates, o.repeats);
      std::printf("| %dx%d | %.1f | - | %.3f | %.1f | - | - | - | - | - | - | - | - | - | - |\n", h,
                  h, flops * 1e-6, t * 1e3, flops / t * 1e-9);
      continue;
    }
    const double peak = std::max(GemmGflops(o.minibatch, h, h, o.repeats),
                                 GemmGflops(h, o.minibatch, h, o.repeats));
    const double fused = ProjectUpdate(cfg, packed, o.minibatch, o.updates, o.repeats);
    Config autograd_cfg = cfg;
    autograd_cfg.ppo.fused_update = false;
    const double autograd = ProjectUpdate(autograd_cfg, packed, o.minibatch, o.updates, o.repeats);
    const double bare = BareUpdate(cfg, packed, o.minibatch, o.updates, o.repeats);
    const double python = PythonUpdate(o.python, h, o.minibatch, o.updates, o.repeats);
    const double helped = ProjectUpdate(cfg, packed, o.minibatch, o.updates, o.repeats, true);
    SetSmallSgemmEnabled(false);  // every product in the BLAS, as before the small kernel
    const double blas_only = ProjectUpdate(cfg, packed, o.minibatch, o.updates, o.repeats);
    SetSmallSgemmEnabled(true);
    const double gflops = flops / fused * 1e-9;
    char py[64] = "-", vs_py[64] = "-";
    if (python > 0) {
      std::snprintf(py, sizeof py, "%.3f", python * 1e3);
      std::snprintf(vs_py, sizeof vs_py, "%.2f", python / fused);
    }
    std::printf(
        "| %dx%d | %.1f | %.1f | %.3f | %.1f | %.0f%% | %.3f | %.3f | %.2f | %s | %s | %.3f | "
        "%.2f | %.3f | %.2f |\n",
        h, h, flops * 1e-6, peak, fused * 1e3, gflops, 100.0 * gflops / peak, autograd * 1e3,
        bare * 1e3, bare / fused, py, vs_py, helped * 1e3, fused / helped, blas_only * 1e3,
        blas_only / fused);
    std::fflush(stdout);
  }
  std::printf(
      "(GFLOP/s counts the matrix products of forward, weight gradients and input "
      "gradients; vs bare and vs python are their time per update over the project's; "
      "2 threads: a second thread computes half of each minibatch, as in training once the "
      "other agent is done; BLAS products: the same update with every matrix product in "
      "OpenBLAS instead of the project's small-product kernel, common/nn/blas.h; GEMM peak is "
      "LibTorch's mm, i.e. OpenBLAS)\n");
  return 0;
}

}  // namespace

void AddBenchLearnerCommand(CLI::App& bench, int* exit_code) {
  auto o = std::make_shared<BenchLearnerOptions>();
  CLI::App* c = bench.add_subcommand(
      "learner", "PPO minibatch update: roofline, project vs bare LibTorch and Python PyTorch");
  c->add_option("--minibatch", o->minibatch, "minibatch size")->capture_default_str();
  c->add_option("--updates", o->updates, "minibatch updates per timed repeat")
      ->capture_default_str();
  c->add_option("--repeats", o->repeats, "repetitions (the best is reported)")
      ->capture_default_str();
  c->add_option("--sizes", o->sizes, "hidden widths, comma-separated (two layers each)")
      ->capture_default_str();
  c->add_option("--python", o->python, "Python PyTorch loop to time beside it (\"\" = none)")
      ->capture_default_str();
  c->add_flag("--project-only", o->project_only, "time only the project's update (for profilers)");
  c->add_option("--seed", o->seed, "seed")->capture_default_str();
  c->callback([o, exit_code] { *exit_code = RunBenchLearner(*o); });
}

}  // namespace cotrain
