// `cotrain bench rollout`: actor steps per second with inference (the Sampler: both agents'
// batched policy forward passes, Gaussian sampling, VectorEnv steps, fragment bookkeeping) on one
// core, for several numbers of env copies E.
#include <ATen/Parallel.h>

#include <CLI/CLI.hpp>
#include <chrono>
#include <cstdio>
#include <memory>

#include "actor/sampler.h"
#include "common/nn/compute_threads.h"
#include "tools/commands.h"

namespace cotrain {
namespace {

struct BenchRolloutOptions {
  std::string envs = "1,16,64,256";
  double seconds = 2.0;
  uint64_t seed = 0;
  std::string config;
  int threads = 1;
};

int RunBenchRollout(const BenchRolloutOptions& o) {
  if (!(o.seconds > 0)) return CommandError("bench rollout", "--seconds must be positive");
  Result<Config> cfg = LoadConfigOrDefault(o.config);
  if (!cfg.ok()) return CommandError("bench rollout", cfg.status().message());
  ConfigureComputeThreads(o.threads);
  std::vector<int> es;
  for (const std::string& s : SplitList(o.envs)) {
    try {
      const int e = std::stoi(s);
      if (e < 1) throw std::invalid_argument(s);
      es.push_back(e);
    } catch (const std::exception&) {
      return CommandError("bench rollout", "--envs: '" + s + "' is not a positive integer");
    }
  }
  using Clock = std::chrono::steady_clock;
  std::printf(
      "bench rollout: Sampler (inference + env), %d LibTorch thread(s), fragment_length %d, "
      "model hidden %zu layers\n",
      o.threads, cfg->train.fragment_length, cfg->model.hidden.size());
  for (int e : es) {
    Sampler sampler(*cfg, e, o.seed);
    Fragment f;
    sampler.Sample(&f);  // warm-up: buffers grow once
    int64_t steps = 0;
    int64_t fragments = 0;
    const auto start = Clock::now();
    double elapsed = 0.0;
    while (elapsed < o.seconds) {
      sampler.Sample(&f);
      steps += f.env_steps();
      ++fragments;
      elapsed = std::chrono::duration<double>(Clock::now() - start).count();
    }
    std::printf(
        "  E=%-4d %10.0f actor steps/s  (%lld steps in %lld fragments, %.2f s, %.2f us/step)\n", e,
        steps / elapsed, static_cast<long long>(steps), static_cast<long long>(fragments), elapsed,
        1e6 * elapsed / steps);
    std::fflush(stdout);
  }
  return 0;
}

}  // namespace

void AddBenchRolloutCommand(CLI::App& bench, int* exit_code) {
  auto o = std::make_shared<BenchRolloutOptions>();
  CLI::App* c = bench.add_subcommand(
      "rollout", "actor steps per second with inference (Sampler) on one core, per E");
  c->add_option("--envs", o->envs, "env copies E, comma-separated")->capture_default_str();
  c->add_option("--seconds", o->seconds, "measuring time per E")->capture_default_str();
  c->add_option("--seed", o->seed, "seed")->capture_default_str();
  c->add_option("--config", o->config, "config YAML (default: configs/default.yaml, built in)");
  c->add_option("--threads", o->threads, "LibTorch threads")->capture_default_str();
  c->callback([o, exit_code] { *exit_code = RunBenchRollout(*o); });
}

}  // namespace cotrain
