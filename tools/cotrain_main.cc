// The `cotrain` command: evaluation, rollouts with traces, export, local training, benchmarks.
#include <CLI/CLI.hpp>
#include <iostream>

#include "common/nn/compute_threads.h"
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
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);
    std::cerr << "cotrain: error: " << e.what() << " (see cotrain --help)" << std::endl;
    return 2;
  }
  return exit_code;
}

}  // namespace

int main(int argc, char** argv) {
  cotrain::ExitWithoutTeardown(cotrain::GuardedMain("cotrain", Main, argc, argv));
}
