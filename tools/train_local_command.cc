// `cotrain train-local`: the whole training loop in one process: Sampler + CoTrainer, the same
// classes the distributed service uses, with metrics, checkpoints and export.
#include <CLI/CLI.hpp>
#include <memory>

#include "common/config/run_flags.h"
#include "common/util/cli.h"
#include "tools/commands.h"
#include "tools/train_loop.h"

namespace cotrain {

namespace {

struct TrainLocalOptions {
  std::string config;
  RunOverrides run;  // --steps, --seed
  std::string run_dir;
  bool resume = false;
  bool quiet = false;
};

int RunTrainLocal(const TrainLocalOptions& o) {
  Result<Config> loaded = LoadConfigOrDefault(o.config);
  if (!loaded.ok()) return CommandError("train-local", loaded.status().message());
  Config cfg = *loaded;
  ApplyRunOverrides(o.run, &cfg);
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
  AddRunOverrideFlags(c, &o->run);
  c->add_option("--run-dir", o->run_dir, "output directory")->required();
  c->add_flag("--resume", o->resume, "continue from the run dir's latest checkpoint");
  c->add_flag("--quiet", o->quiet, "no progress lines");
  c->callback([o, exit_code] { *exit_code = RunTrainLocal(*o); });
}

}  // namespace cotrain
