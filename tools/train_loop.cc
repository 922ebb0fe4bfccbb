#include "tools/train_loop.h"

#include <chrono>
#include <cstdio>
#include <memory>

#include "actor/sampler.h"
#include "common/nn/compute_threads.h"
#include "common/nn/frozen_policy.h"
#include "common/nn/models.h"
#include "learner/training_driver.h"
#include "tools/commands.h"

namespace cotrain {

namespace {

using Clock = std::chrono::steady_clock;

// Seeds of the sampler's streams: a run resumed at iteration i samples from seed + i * stride, so
// that its streams do not repeat those the interrupted run had already used.
constexpr uint64_t kResumeSeedStride = 1000003;

// Batches sampled in this process: one Sampler of train.num_envs copies, fragments until
// train_batch_size env steps are together, always with the trainer's latest weights.
class SamplerBatchSource : public BatchSource {
 public:
  explicit SamplerBatchSource(const Config& config)
      : config_(config), batch_steps_(config.ppo.train_batch_size) {}

  Status Begin(const CoTrainer& trainer) override {
    const uint64_t seed =
        config_.seed + kResumeSeedStride * static_cast<uint64_t>(trainer.counters().iterations);
    sampler_ = std::make_unique<Sampler>(config_, config_.train.num_envs, seed);
    COTRAIN_RETURN_IF_ERROR(sampler_->init_status());
    return sampler_->SetWeights(trainer.Weights());
  }

  bool Next(int64_t /*version*/, TrainBatch* batch) override {
    const auto start = Clock::now();
    while (batch->steps < batch_steps_) {
      batch->fragments.emplace_back();
      sampler_->Sample(&batch->fragments.back());
      const Fragment& f = batch->fragments.back();
      batch->steps += f.env_steps();
      batch->episodes.insert(batch->episodes.end(), f.episodes.begin(), f.episodes.end());
    }
    batch->wait_seconds = std::chrono::duration<double>(Clock::now() - start).count();
    last_steps_ = batch->steps;
    last_seconds_ = batch->wait_seconds;
    return true;
  }

  Status Publish(const PolicyWeights& weights) override { return sampler_->SetWeights(weights); }

  SourceStats Stats() override {
    SourceStats s;
    s.sampled_sps = static_cast<double>(last_steps_) / std::max(last_seconds_, 1e-9);
    return s;  // no lag, nothing dropped: every fragment is acted by the latest weights
  }

 private:
  Config config_;
  std::unique_ptr<Sampler> sampler_;  // made by Begin
  int64_t batch_steps_;
  int64_t last_steps_ = 0;
  double last_seconds_ = 0.0;
};

}  // namespace

int TrainInProcess(const Config& config, const InProcessTrainOptions& o) {
  const std::string& cmd = o.command;
  const Config& cfg = config;
  // A frozen agent or a fixed pool member must load before anything is written.
  if (Status fst = CheckFrozenAgents(cfg); !fst.ok()) return CommandError(cmd, fst.message());
  ConfigureComputeThreads(LearnerIntraOpThreads(cfg.train.num_threads));
  DriverOptions d;
  d.run_dir = o.run_dir;
  d.resume = o.resume;
  d.quiet = o.quiet;
  d.progress = [](const std::string& line) {
    std::printf("%s\n", line.c_str());
    std::fflush(stdout);
  };
  d.info = [cmd](const std::string& line) { std::printf("%s: %s\n", cmd.c_str(), line.c_str()); };
  d.warn = [cmd](const std::string& line) {
    std::fprintf(stderr, "%s: warning: %s\n", cmd.c_str(), line.c_str());
  };
  d.error = [cmd](const std::string& line) {
    std::fprintf(stderr, "%s: error: %s\n", cmd.c_str(), line.c_str());
  };
  TrainingDriver driver(cfg, d);
  SamplerBatchSource source(cfg);
  if (Status st = driver.Start(&source); !st.ok()) {
    return RuntimeError(cmd, (o.resume ? "cannot resume: " : "cannot start: ") + st.message());
  }

  const int E = cfg.train.num_envs, L = cfg.train.fragment_length;
  const int fragments = std::max(1, (cfg.ppo.train_batch_size + E * L - 1) / (E * L));
  const auto widths = [&](AgentId a) {
    std::string w;
    for (int h : AgentModel(cfg.model, a).hidden) w += (w.empty() ? "" : "x") + std::to_string(h);
    return w;
  };
  std::string model = widths(AgentId::kObserver);
  if (widths(AgentId::kTarget) != model) {
    model = "observer " + model + ", target " + widths(AgentId::kTarget);
  }
  std::printf(
      "%s: %lld steps, %d envs x %d steps x %d fragments = %d samples per batch, "
      "%d epochs of minibatches of %d, model [%s], threads %d, seed %llu\n",
      cmd.c_str(), static_cast<long long>(cfg.train.total_steps), E, L, fragments,
      fragments * E * L, cfg.ppo.num_sgd_iter, cfg.ppo.sgd_minibatch_size, model.c_str(),
      cfg.train.num_threads, static_cast<unsigned long long>(cfg.seed));
  const auto start = Clock::now();
  if (Status st = driver.Run(&source); !st.ok()) return RuntimeError(cmd, st.message());
  if (Status st = driver.Finish(&source); !st.ok()) return RuntimeError(cmd, st.message());
  const double wall = std::chrono::duration<double>(Clock::now() - start).count();
  std::printf(
      "%s: done: %lld env steps in %.1f s wall (sampling %.1f s, training %.1f s), "
      "%lld iterations; exported %s/%s\n",
      cmd.c_str(), static_cast<long long>(driver.steps_trained_here()), wall, driver.wait_seconds(),
      driver.train_seconds(), static_cast<long long>(driver.trainer().counters().iterations),
      driver.export_dir().c_str(), ExportedPolicyFiles(cfg));
  return 0;
}

}  // namespace cotrain
