// `cotrain train-local`: the whole training loop in one process: Sampler + CoTrainer, the same
// classes the distributed service uses, with metrics, checkpoints and export.
#include <CLI/CLI.hpp>
#include <memory>

#include "common/util/cli.h"
#include "tools/commands.h"
#include "tools/train_loop.h"

namespace cotrain {

namespace {

struct TrainLocalOptions {
  std::string config;
  long long steps = 0;
  uint64_t seed = 0;
  bool seed_set = false;
  bool steps_set = false;
  std::string run_dir;
  bool resume = false;
  bool quiet = false;
};

int RunTrainLocal(const TrainLocalOptions& o) {
  Result<Config> loaded = LoadConfigOrDefault(o.config);
  if (!loaded.ok()) return CommandError("train-local", loaded.status().message());
  Config cfg = *loaded;
  if (o.steps_set) cfg.train.total_steps = o.steps;
  if (o.seed_set) cfg.seed = o.seed;
  InProcessTrainOptions t;
  t.command = "train-local";
  t.run_dir = o.run_dir;
  t.resume = o.resume;
  t.quiet = o.quiet;
  return TrainInProcess(cfg, t);
}

}  // namespace

void AddTrainLocalCommand(CLI::App& app, int* exit_code) {
  auto o = std::make_shared<TrainLocalOptions>();
  CLI::App* c = app.add_subcommand("train-local", "co-train both agents in one process");
  c->add_option("--config", o->config, "config YAML (default: configs/default.yaml, built in)");
  auto* steps = c->add_option("--steps", o->steps, "env step budget (overrides train.total_steps)")
                    ->check(AtLeast(1));
  auto* seed =
      c->add_option("--seed", o->seed, "seed (overrides the config's seed)")->check(WholeNumber());
  c->add_option("--run-dir", o->run_dir, "output directory")->required();
  c->add_flag("--resume", o->resume, "continue from the run dir's latest checkpoint");
  c->add_flag("--quiet", o->quiet, "no progress lines");
  c->callback([o, exit_code, seed, steps] {
    o->seed_set = seed->count() > 0;
    o->steps_set = steps->count() > 0;
    *exit_code = RunTrainLocal(*o);
  });
}

}  // namespace cotrain
