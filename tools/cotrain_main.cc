// The `cotrain` command: evaluation, rollouts with traces, export, local training, benchmarks.
#include <CLI/CLI.hpp>

#include "common/nn/compute_threads.h"
#include "common/util/cli.h"
#include "common/util/main_guard.h"
#include "tools/commands.h"
#include "tools/registrations.h"

namespace {

int Main(int argc, char** argv) {
  // One compute thread unless a command's config gives it more (train-local, exploit, bench).
  cotrain::ConfigureComputeThreads(1);
  CLI::App app{"cotrain: co-training an observer and an evading target (see README.md)"};
  app.require_subcommand(1);
  int exit_code = 0;
  cotrain::RegisterAll(app, &exit_code);
  if (const int rc = cotrain::ParseCommandLine(app, argc, argv, "cotrain"); rc >= 0) return rc;
  return exit_code;
}

}  // namespace

int main(int argc, char** argv) {
  cotrain::ExitWithoutTeardown(cotrain::GuardedMain("cotrain", Main, argc, argv));
}
