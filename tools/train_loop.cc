#include "tools/train_loop.h"

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <memory>

#include "actor/sampler.h"
#include "learner/co_trainer.h"
#include "learner/eval/periodic_evaluator.h"
#include "common/nn/compute_threads.h"
#include "common/nn/frozen_policy.h"
#include "learner/learning_health.h"
#include "learner/metrics.h"
#include "tools/commands.h"

namespace cotrain {

int TrainInProcess(const Config& config, const InProcessTrainOptions& o) {
  const std::string& cmd = o.command;
  const Config& cfg = config;
  // A frozen agent (issue 9) must load before anything is written.
  if (Status fst = CheckFrozenAgents(cfg); !fst.ok()) return CommandError(cmd, fst.message());
  ConfigureComputeThreads(LearnerIntraOpThreads(cfg.train.num_threads));
  const int E = cfg.train.num_envs, L = cfg.train.fragment_length;
  const int fragments_per_batch =
      std::max(1, (cfg.ppo.train_batch_size + E * L - 1) / (E * L));

  CoTrainer trainer(cfg);
  if (o.resume) {
    Result<std::string> latest = CoTrainer::LatestCheckpoint(o.run_dir);
    if (latest.ok()) {
      Status st = trainer.LoadCheckpoint(*latest);
      if (!st.ok()) return CommandError(cmd, st.message());
      std::printf("resumed from %s at %lld env steps\n", latest->c_str(),
                  static_cast<long long>(trainer.counters().env_steps));
    }
  }
  // The sampler's streams continue differently after a resume: seed by the iteration reached.
  Sampler sampler(cfg, E, cfg.seed + 1000003ULL * static_cast<uint64_t>(trainer.counters().iterations));
  if (!sampler.init_status().ok()) return CommandError(cmd, sampler.init_status().message());
  MetricsWriter metrics;
  Status st = metrics.Open(o.run_dir);
  if (!st.ok()) return CommandError(cmd, st.message());

  std::printf("%s: %lld steps, %d envs x %d steps x %d fragments = %d samples per batch, "
              "%d epochs of minibatches of %d, model [%s], threads %d, seed %llu\n",
              cmd.c_str(), static_cast<long long>(cfg.train.total_steps), E, L, fragments_per_batch,
              fragments_per_batch * E * L, cfg.ppo.num_sgd_iter, cfg.ppo.sgd_minibatch_size,
              [&] {
                std::string s;
                for (int h : cfg.model.hidden) s += (s.empty() ? "" : "x") + std::to_string(h);
                return s;
              }().c_str(),
              cfg.train.num_threads, static_cast<unsigned long long>(cfg.seed));
  using Clock = std::chrono::steady_clock;
  const auto start = Clock::now();
  const int64_t start_steps = trainer.counters().env_steps;
  std::vector<Fragment> batch(fragments_per_batch);
  EpisodeWindow window(100);
  PeriodicEvaluator evaluator(cfg);
  LearningHealth health(cfg);
  double sample_s = 0.0, train_s = 0.0;
  while (trainer.counters().env_steps < cfg.train.total_steps) {
    const auto t0 = Clock::now();
    st = sampler.SetWeights(trainer.Weights());
    if (!st.ok()) return CommandError(cmd, st.message());
    for (auto& f : batch) {
      sampler.Sample(&f);
      window.Add(f.episodes);
    }
    const auto t1 = Clock::now();
    const TrainReport rep = trainer.Train(batch);
    const auto t2 = Clock::now();
    sample_s += std::chrono::duration<double>(t1 - t0).count();
    train_s += std::chrono::duration<double>(t2 - t1).count();
    MetricsRow row;
    row.iteration = trainer.counters().iterations;
    row.env_steps = trainer.counters().env_steps;
    row.total_steps = cfg.train.total_steps;
    row.elapsed_s = std::chrono::duration<double>(t2 - start).count();
    row.steps_per_s = static_cast<double>(row.env_steps - start_steps) / row.elapsed_s;
    row.version = rep.version;
    row.episodes = trainer.counters().episodes;
    row.train_seconds = rep.seconds;
    for (int a = 0; a < kNumAgents; ++a) row.agents[a] = rep.agents[a];
    for (const std::string& w : health.Update(row.iteration, rep.agents, rep.trained)) {
      std::fprintf(stderr, "%s: warning: %s\n", cmd.c_str(), w.c_str());
    }
    window.Fill(&row);
    row.extra = {{"sample_seconds", std::chrono::duration<double>(t1 - t0).count()},
                 {"lr", trainer.CurrentLr()}};
    AddPoolColumns(trainer, rep, &row);
    st = evaluator.Update(row.iteration, trainer, &row);
    if (!st.ok()) std::fprintf(stderr, "%s: evaluation skipped: %s\n", cmd.c_str(), st.message().c_str());
    st = metrics.Append(row);
    if (!st.ok()) return CommandError(cmd, st.message());
    if (!o.quiet) {
      std::printf("%s%s\n", MetricsWriter::FormatProgress(row).c_str(),
                  evaluator.ProgressSuffix().c_str());
    }
    std::fflush(stdout);
    if (row.iteration % cfg.train.checkpoint_every == 0) {
      st = trainer.SaveCheckpoint(o.run_dir);
      if (!st.ok()) return CommandError(cmd, st.message());
    }
  }
  st = trainer.SaveCheckpoint(o.run_dir);
  if (!st.ok()) return CommandError(cmd, st.message());
  const std::string export_dir = (std::filesystem::path(o.run_dir) / "export").string();
  st = trainer.Export(export_dir);
  if (!st.ok()) return CommandError(cmd, st.message());
  const double wall = std::chrono::duration<double>(Clock::now() - start).count();
  const char* exported = ExportedPolicyFiles(cfg);  // a frozen agent is not exported
  std::printf("%s: done: %lld env steps in %.1f s wall (sampling %.1f s, training %.1f s), "
              "%lld iterations; exported %s/%s\n",
              cmd.c_str(), static_cast<long long>(trainer.counters().env_steps - start_steps), wall, sample_s,
              train_s, static_cast<long long>(trainer.counters().iterations), export_dir.c_str(),
              exported);
  return 0;
}

}  // namespace cotrain
