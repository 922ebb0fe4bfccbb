// cotrain-learner --config FILE --listen HOST:PORT --run-dir DIR [--resume] [--steps S]
//                 [--threads T] [--debug-train-delay-ms MS (testing only)]
//                 [--tls-cert F --tls-key F] [--token-file F] [--insecure] [--health-addr H:P]
//                 [--metrics-addr H:P]
//                 [--world-size N --rank R --rendezvous HOST:PORT [--group-host H]
//                  [--group-timeout S] [--verify-every K] [--rank-cpu C]]
// Serves cotrain.v1 to the actors and trains both agents; exits 0 at the step budget (after
// exporting RUN_DIR/export/{observer,target}.pt) or on SIGINT/SIGTERM (after a checkpoint); 2 on
// bad flags, config or security files (docs/service.md, "Security").
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <csignal>
#include <cstdlib>
#include <stdexcept>

#include "common/config/default_config.h"
#include "common/config/run_flags.h"
#include "common/nn/compute_threads.h"
#include "common/util/cli.h"
#include "common/util/host_port.h"
#include "common/util/main_guard.h"
#include "learner/gloo_group.h"
#include "learner/server/learner_run.h"
#include "proto/wire/security.h"

namespace {

constexpr const char* kProgram = "cotrain-learner";

// The flags that are not LearnerOptions fields, and the options whose presence matters.
struct LearnerFlags {
  std::string config_path;
  cotrain::RunOverrides run;  // --steps, --seed
  int threads = 0;
  bool debug_throw = false;  // hidden, for tests: an exception that nothing below catches
  cotrain::wire::SecurityFlags sec;
  std::string token_on_cli;  // hidden: only to explain the refusal
};

// Declares every flag of cotrain-learner on `app`, into *o and *f. Longer than 80 lines on purpose:
// it is the flag table, one statement a flag, in --help's order.
void AddFlags(CLI::App* app, cotrain::server::LearnerOptions* o, LearnerFlags* f) {
  app->footer(
      "Exit codes: 0 step budget reached (exported) or SIGINT/SIGTERM (checkpointed); "
      "1 runtime error (cannot listen, checkpoint/export failed); 2 bad flags, config, "
      "certificate/key/token files, or a non-loopback --listen without TLS and a token "
      "(and no --insecure).\nSee docs/service.md, section Security.");
  app->add_option("--config", f->config_path,
                  "config YAML (default: configs/default.yaml, built in)");
  app->add_option("--listen", o->listen, "address to serve on, HOST:PORT")->capture_default_str();
  app->add_option("--run-dir", o->run_dir, "checkpoints, metrics.csv, export/")->required();
  app->add_flag("--resume", o->resume,
                "continue from the newest loadable checkpoint in --run-dir (error if none)");
  cotrain::AddRunOverrideFlags(app, &f->run);
  app->add_option("--threads", f->threads,
                  "update threads (overrides train.num_threads; 1: the agents one after the other)")
      ->check(CLI::Range(1, 256));
  // Hidden, for tests only (tests/service/bounded_test.cc): a deliberately slow learner.
  app->add_option("--debug-train-delay-ms", o->debug_train_delay_ms,
                  "testing: sleep this long after every training iteration, ms")
      ->check(CLI::Range(0, 600000))
      ->group("");
  app->add_option("--port-file", o->port_file,
                  "once listening, write the bound port to this file (with --listen HOST:0)");
  app->add_option("--wait-for-actors", o->wait_for_actors,
                  "start training only once this many actors have registered (default 0: at once)")
      ->check(CLI::Range(0, 100000));
  app->add_option("--world-size", o->group.world_size,
                  "learner ranks training together, data-parallel (default 1: this one alone)")
      ->check(CLI::Range(1, 1024))
      ->group("Learner ranks");
  app->add_option("--rank", o->group.rank, "this rank, 0 .. world-size - 1 (rank 0 keeps the run)")
      ->check(CLI::Range(0, 1023))
      ->group("Learner ranks");
  app->add_option("--rendezvous", o->group.rendezvous,
                  "HOST:PORT where rank 0 serves the ranks' rendezvous (every rank the same)")
      ->group("Learner ranks");
  app->add_option("--group-host", o->group.host,
                  "address the other ranks reach this one at (default: 127.0.0.1 for a loopback "
                  "rendezvous, else the host name)")
      ->group("Learner ranks");
  app->add_option("--group-timeout", o->group.timeout_s,
                  "s: a rank that does not answer within this long stops the group with an error")
      ->check(CLI::Range(1.0, 86400.0))
      ->capture_default_str()
      ->group("Learner ranks");
  app->add_option("--rank-cpu", o->group.cpu,
                  "ranks sharing a host: this rank's CPU, which in each update the thread of the "
                  "agent still training keeps once the other agent is done (scripts/train.sh "
                  "gives rank r the r-th CPU; default -1: none)")
      ->check(CLI::Range(-1, 1 << 20))
      ->group("Learner ranks");
  app->add_option("--verify-every", o->verify_every,
                  "iterations between checks that every rank holds the same weights (0: never)")
      ->check(CLI::Range(0, 1000000))
      ->capture_default_str()
      ->group("Learner ranks");
  app->add_flag("--debug-throw", f->debug_throw, "testing: throw from main after parsing")
      ->group("");
  app->add_option("--tls-cert", f->sec.tls_cert_file,
                  "serve TLS with this PEM certificate (chain); needs --tls-key")
      ->group("Security");
  app->add_option("--tls-key", f->sec.tls_key_file, "PEM private key of --tls-cert")
      ->group("Security");
  app->add_option("--token-file", f->sec.token_file,
                  "require this shared token (file, one line) on every actor call; without it the "
                  "environment variable COTRAIN_TOKEN is used if set. Never on the command line.")
      ->group("Security");
  app->add_flag("--insecure", f->sec.insecure,
                "allow a non-loopback --listen address without TLS and a token (loopback "
                "127.0.0.0/8, ::1, localhost is always allowed)")
      ->group("Security");
  app->add_option("--metrics-addr", o->metrics_addr,
                  "serve Prometheus metrics (plaintext HTTP, GET /metrics, read-only) on this "
                  "HOST:PORT, e.g. 0.0.0.0:9100 (default: off; docs/metrics.md)");
  app->add_option(
         "--health-addr", o->health_addr,
         "also serve only grpc.health.v1.Health on this HOST:PORT in plaintext, for probes "
         "without TLS or token (default: off; on --listen health needs no token)")
      ->group("Security");
  app->add_option("--token", f->token_on_cli, "refused: use --token-file or COTRAIN_TOKEN")
      ->group("");  // hidden: only to explain the refusal
}

// The ranks' flags together, and every address by one rule, before anything starts. -1 when they
// are fine, else the exit code (the error printed).
int CheckGroupAndAddresses(const cotrain::server::LearnerOptions& o) {
  if (o.group.world_size == 1 &&
      (o.group.rank != 0 || !o.group.rendezvous.empty() || o.group.cpu != -1)) {
    return cotrain::ErrorExit(kProgram,
                              "--rank, --rendezvous and --rank-cpu need --world-size >= 2");
  }
  if (o.group.world_size > 1) {
    if (o.group.rank >= o.group.world_size) {
      return cotrain::ErrorExit(kProgram,
                                "--rank " + std::to_string(o.group.rank) + " is outside 0.." +
                                    std::to_string(o.group.world_size - 1) + " (--world-size " +
                                    std::to_string(o.group.world_size) + ")");
    }
    if (o.group.rendezvous.empty()) {
      return cotrain::ErrorExit(kProgram, "--world-size " + std::to_string(o.group.world_size) +
                                              " needs --rendezvous HOST:PORT (rank 0's address, "
                                              "the same on every rank)");
    }
  }
  // Every address by one rule (common/util/host_port.h) before anything starts: the same message
  // with or without --insecure, and no run dir or metrics.csv for an address that cannot work.
  const struct {
    const char* flag;
    const std::string& addr;
    bool bind;
  } addresses[] = {{"--listen", o.listen, true},
                   {"--metrics-addr", o.metrics_addr, true},
                   {"--health-addr", o.health_addr, true},
                   {"--rendezvous", o.group.rendezvous, false}};
  for (const auto& a : addresses) {
    if (a.addr.empty() || a.addr.rfind("unix:", 0) == 0 || a.addr.rfind("unix-abstract:", 0) == 0) {
      continue;
    }
    const cotrain::Result<cotrain::HostPort> hp =
        a.bind ? cotrain::ParseHostPort(a.addr, a.flag) : cotrain::ParseRendezvous(a.addr);
    if (!hp.ok()) return cotrain::ErrorExit(kProgram, hp.status().message());
    if (!a.bind) continue;
    const cotrain::Result<cotrain::SocketAddress> sa = cotrain::ResolveForBind(*hp, a.addr, a.flag);
    if (!sa.ok()) return cotrain::ErrorExit(kProgram, sa.status().message());
  }
  return -1;
}

// The token refusal, the TLS files and the token, and the --insecure warning. -1 or the exit code.
int LoadSecurity(const CLI::App& app, LearnerFlags* f, cotrain::server::LearnerOptions* o) {
  const cotrain::Status token_refused =
      cotrain::wire::RefuseTokenOnCommandLine(!f->token_on_cli.empty() || app.count("--token") > 0);
  if (!token_refused.ok()) return cotrain::ErrorExit(kProgram, token_refused.message());
  f->sec.listen = o->listen;
  f->sec.env_token = std::getenv("COTRAIN_TOKEN");
  cotrain::Result<cotrain::wire::ServerSecurity> security =
      cotrain::wire::LoadServerSecurity(f->sec);
  if (!security.ok()) return cotrain::ErrorExit(kProgram, security.status().message());
  o->security = std::move(*security);
  o->insecure = f->sec.insecure;
  if (f->sec.insecure) {
    spdlog::warn("--insecure: {} {}", o->listen,
                 o->security.tls() && !o->security.token.empty()
                     ? "(TLS and token are set anyway)"
                     : "accepts actors without TLS and/or a token; anyone who can reach it can "
                       "feed the run");
  }

  return -1;
}

int Main(int argc, char** argv) {
  cotrain::server::LearnerOptions o;
  o.listen = "127.0.0.1:50051";
  LearnerFlags f;
  CLI::App app{"cotrain-learner: PPO co-training of observer and target for N cotrain-actors"};
  AddFlags(&app, &o, &f);
  if (const int rc = cotrain::ParseCommandLine(app, argc, argv, kProgram); rc >= 0) return rc;
  if (const int rc = CheckGroupAndAddresses(o); rc >= 0) return rc;
  if (f.debug_throw) throw std::runtime_error("--debug-throw: an exception no code catches");
  if (const int rc = LoadSecurity(app, &f, &o); rc >= 0) return rc;
  cotrain::Result<cotrain::Config> cfg = cotrain::LoadConfigOrDefault(f.config_path);
  if (!cfg.ok()) return cotrain::ErrorExit(kProgram, cfg.status().message());
  o.config = *cfg;
  cotrain::ApplyRunOverrides(f.run, &o.config);
  if (f.threads > 0) o.config.train.num_threads = f.threads;
  cotrain::ConfigureComputeThreads(cotrain::LearnerIntraOpThreads(o.config.train.num_threads));
  std::signal(SIGPIPE, SIG_IGN);
  o.stop = cotrain::InstallStopSignals();
  const int rc = cotrain::server::RunLearner(o);
  const cotrain::CpuTimes cpu = cotrain::ProcessCpuTimes();
  spdlog::info("learner CPU time: {:.1f} s user + {:.1f} s system", cpu.user, cpu.system);
  return rc;
}

}  // namespace

int main(int argc, char** argv) {
  cotrain::ExitWithoutTeardown(cotrain::GuardedMain("cotrain-learner", Main, argc, argv));
}
