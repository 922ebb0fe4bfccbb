// cotrain-actor --learner HOST:PORT --envs E --seed K
// Steps E environment copies with both agents' current policies and streams fragments to the
// learner until it says stop (exit 0) or SIGINT/SIGTERM arrives (exit 0).
#include <ATen/Parallel.h>
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <csignal>
#include <sys/resource.h>

#include "actor/client/actor_client.h"

namespace {
std::atomic<bool> g_stop{false};
void OnSignal(int) { g_stop.store(true); }
}  // namespace

int main(int argc, char** argv) {
  cotrain::actor::ActorOptions o;
  CLI::App app{"cotrain-actor: samples episodes for a cotrain-learner"};
  app.add_option("--learner", o.learner, "learner address HOST:PORT")->required();
  app.add_option("--envs", o.envs, "environment copies E")->capture_default_str()->check(
      CLI::Range(1, 65536));
  app.add_option("--seed", o.seed, "base seed of this actor's environments and sampling")
      ->capture_default_str();
  app.add_option("--name", o.name, "name in the learner's logs (default host:pid)");
  app.add_option("--max-message-mb", o.max_message_mb, "gRPC message size limit, MiB")
      ->capture_default_str()->check(CLI::Range(1, 1024));
  app.add_option("--give-up-after", o.give_up_s,
                 "exit 3 after this many seconds without a learner (0 = retry forever)")
      ->capture_default_str();
  int threads = 1;
  app.add_option("--threads", threads, "LibTorch threads")->capture_default_str()->check(
      CLI::Range(1, 256));
  CLI11_PARSE(app, argc, argv);
  at::set_num_threads(threads);
  at::set_num_interop_threads(1);
  std::signal(SIGINT, OnSignal);
  std::signal(SIGTERM, OnSignal);
  o.stop = &g_stop;
  cotrain::actor::ActorStats stats;
  const int rc = cotrain::actor::RunActor(o, &stats);
  spdlog::info("actor exits {}: {} fragments, {} env steps sent, {} weight updates, {} sessions", rc,
               stats.fragments_sent, stats.steps_sent, stats.weight_updates, stats.sessions);
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  spdlog::info("actor CPU time: {:.1f} s user + {:.1f} s system",
               u.ru_utime.tv_sec + u.ru_utime.tv_usec * 1e-6, u.ru_stime.tv_sec + u.ru_stime.tv_usec * 1e-6);
  return rc;
}
