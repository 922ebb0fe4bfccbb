// cotrain-learner --config FILE --listen HOST:PORT --run-dir DIR [--resume] [--steps S]
//                 [--debug-train-delay-ms MS (testing only)]
// Serves cotrain.v1 to the actors and trains both agents; exits 0 at the step budget (after
// exporting RUN_DIR/export/{observer,target}.pt) or on SIGINT/SIGTERM (after a checkpoint).
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <csignal>
#include <sys/resource.h>

#include "common/config/config.h"
#include "learner/server/learner_run.h"

namespace {
std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop.store(true); }
}  // namespace

int main(int argc, char** argv) {
  std::string config_path;
  long long steps = 0;
  cotrain::server::LearnerOptions o;
  o.listen = "127.0.0.1:50051";
  CLI::App app{"cotrain-learner: PPO co-training of observer and target for N cotrain-actors"};
  app.add_option("--config", config_path, "config YAML (default: built-in defaults)");
  app.add_option("--listen", o.listen, "address to serve on, HOST:PORT")->capture_default_str();
  app.add_option("--run-dir", o.run_dir, "checkpoints, metrics.csv, export/")->required();
  app.add_flag("--resume", o.resume,
               "continue from the newest loadable checkpoint in --run-dir (error if none)");
  app.add_option("--steps", steps, "environment step budget (overrides train.total_steps)")
      ->check(CLI::PositiveNumber);
  unsigned long long seed = 0;
  CLI::Option* seed_opt = app.add_option("--seed", seed, "base seed of the run (overrides seed)");
  // Hidden, for tests only (tests/service/bounded_test.cc): a deliberately slow learner.
  app.add_option("--debug-train-delay-ms", o.debug_train_delay_ms,
                 "testing: sleep this long after every training iteration, ms")
      ->check(CLI::Range(0, 600000))
      ->group("");
  CLI11_PARSE(app, argc, argv);

  cotrain::Result<cotrain::Config> cfg =
      config_path.empty() ? cotrain::Result<cotrain::Config>(cotrain::Config{})
                          : cotrain::LoadConfigFromFile(config_path);
  if (!cfg.ok()) {
    spdlog::error("{}", cfg.status().message());
    return 2;
  }
  o.config = *cfg;
  if (steps > 0) o.config.train.total_steps = steps;
  if (seed_opt->count() > 0) o.config.seed = seed;
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  std::signal(SIGPIPE, SIG_IGN);
  o.stop = &g_stop;
  const int rc = cotrain::server::RunLearner(o);
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  spdlog::info("learner CPU time: {:.1f} s user + {:.1f} s system",
               u.ru_utime.tv_sec + u.ru_utime.tv_usec * 1e-6, u.ru_stime.tv_sec + u.ru_stime.tv_usec * 1e-6);
  return rc;
}
