// `cotrain export --checkpoint DIR --out-dir DIR`: docs/model.md, section 12 TorchScript files from
// a checkpoint (DIR may also be a run directory: its latest complete checkpoint).
#include <CLI/CLI.hpp>
#include <cstdio>
#include <memory>

#include "common/nn/checkpoint_files.h"
#include "learner/co_trainer.h"
#include "tools/commands.h"

namespace cotrain {

namespace {

struct ExportOptions {
  std::string checkpoint;
  std::string out_dir;
};

int RunExport(const ExportOptions& o) {
  Result<std::string> dir = ResolveCheckpointDir(o.checkpoint);
  if (!dir.ok()) return CommandError("export", dir.status().message());
  Result<Config> cfg = LoadCheckpointConfig(*dir);
  if (!cfg.ok()) return CommandError("export", cfg.status().message());
  CoTrainer trainer(*cfg);
  Status st = trainer.LoadCheckpoint(*dir);
  if (!st.ok()) return CommandError("export", st.message());
  st = trainer.Export(o.out_dir);  // a failure here is I/O while working (a full disk): exit 1
  if (!st.ok()) return RuntimeError("export", st.message());
  std::printf("exported %s (%lld env steps, version %lld) to %s/observer.pt and %s/target.pt\n",
              dir->c_str(), static_cast<long long>(trainer.counters().env_steps),
              static_cast<long long>(trainer.version()), o.out_dir.c_str(), o.out_dir.c_str());
  return 0;
}

}  // namespace

void AddExportCommand(CLI::App& app, int* exit_code) {
  auto o = std::make_shared<ExportOptions>();
  CLI::App* c = app.add_subcommand("export", "write TorchScript policies from a checkpoint");
  c->add_option("--checkpoint", o->checkpoint, "checkpoint directory (or run directory)")
      ->required();
  c->add_option("--out-dir", o->out_dir, "output directory")->required();
  c->callback([o, exit_code] { *exit_code = RunExport(*o); });
}

}  // namespace cotrain
