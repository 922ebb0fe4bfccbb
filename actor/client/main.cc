// cotrain-actor --learner HOST:PORT[,HOST:PORT...] --envs E --seed K [--learner-start I]
//               [--tls-ca F [--tls-server-name N]] [--token-file F]
// Steps E environment copies with both agents' current policies and streams fragments to the
// learner until it says stop (exit 0) or SIGINT/SIGTERM arrives (exit 0). Other exit codes:
// 1 a runtime error, 2 bad flags, security files or --token, or refused by the learner, 3 gave
// up (--give-up-after), 4 token refused, 5 the learner's TLS certificate did not verify
// (docs/service.md).
#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <cstdlib>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "actor/client/actor_client.h"
#include "common/nn/compute_threads.h"
#include "common/util/cli.h"
#include "common/util/host_port.h"
#include "common/util/main_guard.h"
#include "common/util/metrics_exporter.h"
#include "proto/wire/security.h"

namespace {

constexpr const char* kProgram = "cotrain-actor";

// The flags that are not ActorOptions fields, and the options whose presence matters.
struct ActorFlags {
  std::string learners;  // --learner, comma-separated
  int learner_start = -1;
  CLI::Option* seed_opt = nullptr;
  std::string metrics_addr;
  int threads = 1;
  std::string ca_file;
  std::string token_file;
  std::string token_on_cli;  // hidden: only to explain the refusal
};

// Declares every flag of cotrain-actor on `app`, into *o and *f. Longer than 80 lines on purpose:
// it is the flag table, one statement a flag, in --help's order.
void AddFlags(CLI::App* app, cotrain::actor::ActorOptions* o, ActorFlags* f) {
  app->footer(
      "Exit codes: 0 the learner said stop (or its run had finished) or SIGINT/SIGTERM; "
      "1 a runtime error; 2 bad flags, an unreadable or invalid --tls-ca/--token-file, "
      "--token given, or refused by the learner (protocol, shapes); 3 --give-up-after expired; 4 "
      "the learner refused the "
      "token (UNAUTHENTICATED); 5 the learner's TLS certificate did not verify.\n"
      "See docs/service.md, section Security.");
  app->add_option("--learner", f->learners,
                  "learner address HOST:PORT, or every learner rank's, comma-separated: the actor "
                  "feeds one (--learner-start) and moves to the next when it stays unreachable")
      ->required();
  app->add_option("--learner-start", f->learner_start,
                  "index in the --learner list of this actor's home rank (default: a hash of "
                  "--name, so replicas sharing one list spread over the ranks)")
      ->check(cotrain::AtLeast(0));
  app->add_option("--failover-after", o->failover_s,
                  "with several --learner addresses: move to the next after this many seconds "
                  "without an answer")
      ->capture_default_str()
      ->check(cotrain::Above(0));
  app->add_option("--envs", o->envs, "environment copies E")
      ->capture_default_str()
      ->check(CLI::Range(1, 65536));
  f->seed_opt =
      app->add_option("--seed", o->seed,
                      "base seed of this actor's environments and sampling (default: one of its "
                      "own from the pid and the time, logged)")
          ->check(cotrain::WholeNumber());
  app->add_option("--name", o->name, "name in the learner's logs (default host:pid)");
  app->add_option("--max-message-mb", o->max_message_mb, "gRPC message size limit, MiB")
      ->capture_default_str()
      ->check(CLI::Range(1, 1024));
  app->add_option("--give-up-after", o->give_up_s,
                  "exit 3 after this many seconds without a learner (0 = retry forever)")
      ->capture_default_str()
      ->check(cotrain::AtLeast(0));
  app->add_option("--metrics-addr", f->metrics_addr,
                  "serve Prometheus metrics (plaintext HTTP, GET /metrics, read-only) on this "
                  "HOST:PORT, e.g. 0.0.0.0:9100 (default: off; docs/metrics.md)");
  app->add_option("--threads", f->threads,
                  "compute threads of the policies' inference (LibTorch intra-op; OpenBLAS runs "
                  "on them)")
      ->capture_default_str()
      ->check(CLI::Range(1, 256));
  app->add_option("--tls-ca", f->ca_file,
                  "connect with TLS and verify the learner's certificate against these PEM CA "
                  "certificates (e.g. ca.pem of scripts/make_certs.sh)")
      ->group("Security");
  app->add_option("--tls-server-name", o->tls_server_name,
                  "name to check in the learner's certificate instead of the host of --learner")
      ->group("Security");
  app->add_option("--token-file", f->token_file,
                  "send the shared token in this file with every call; without it the environment "
                  "variable COTRAIN_TOKEN is used if set. Never on the command line.")
      ->group("Security");
  app->add_option("--token", f->token_on_cli, "refused: use --token-file or COTRAIN_TOKEN")
      ->group("");
}

// --learner's addresses (each by the one HOST:PORT rule), --metrics-addr and --learner-start:
// fills o->learner and o->other_learners in this actor's order. -1 or the exit code.
int ResolveLearners(const ActorFlags& f, cotrain::actor::ActorOptions* o,
                    std::vector<std::pair<std::string, cotrain::HostPort>>* parsed) {
  std::vector<std::string> addresses;
  for (size_t begin = 0; begin <= f.learners.size();) {
    const size_t comma = std::min(f.learners.find(',', begin), f.learners.size());
    addresses.push_back(f.learners.substr(begin, comma - begin));
    begin = comma + 1;
  }
  for (const std::string& a : addresses) {
    if (a.rfind("unix:", 0) == 0) continue;  // a gRPC unix-socket target
    const cotrain::Result<cotrain::HostPort> hp = cotrain::ParseHostPort(a, "--learner");
    if (!hp.ok()) return cotrain::ErrorExit(kProgram, hp.status().message());
    parsed->emplace_back(a, *hp);
  }
  if (!f.metrics_addr.empty()) {
    const cotrain::Result<cotrain::HostPort> hp =
        cotrain::ParseHostPort(f.metrics_addr, "--metrics-addr");
    if (!hp.ok()) return cotrain::ErrorExit(kProgram, hp.status().message());
  }
  if (f.learner_start >= static_cast<int>(addresses.size())) {
    return cotrain::ErrorExit(kProgram, "--learner-start " + std::to_string(f.learner_start) +
                                            " but --learner has " +
                                            std::to_string(addresses.size()) + " address(es)");
  }
  if (o->name.empty()) o->name = cotrain::actor::DefaultActorName();
  addresses = cotrain::actor::LearnerOrder(addresses, f.learner_start, o->name);
  o->learner = addresses[0];
  o->other_learners.assign(addresses.begin() + 1, addresses.end());
  return -1;
}

// The token refusal, the CA file and the token; warns for a token sent in plaintext to a host
// that is not loopback (common/util/host_port.h's rule). -1 or the exit code.
int LoadSecurity(const CLI::App& app, const ActorFlags& f,
                 const std::vector<std::pair<std::string, cotrain::HostPort>>& learners,
                 cotrain::actor::ActorOptions* o) {
  const cotrain::Status token_refused =
      cotrain::wire::RefuseTokenOnCommandLine(!f.token_on_cli.empty() || app.count("--token") > 0);
  if (!token_refused.ok()) return cotrain::ErrorExit(kProgram, token_refused.message());
  if (!o->tls_server_name.empty() && f.ca_file.empty()) {
    return cotrain::ErrorExit(kProgram, "--tls-server-name needs --tls-ca");
  }
  if (!f.ca_file.empty()) {
    cotrain::Result<std::string> ca = cotrain::wire::ReadCertificatesPem(f.ca_file, "--tls-ca");
    if (!ca.ok()) return cotrain::ErrorExit(kProgram, ca.status().message());
    o->tls_ca_pem = std::move(*ca);
  }
  cotrain::Result<std::string> token =
      cotrain::wire::LoadToken(f.token_file, std::getenv(cotrain::wire::kTokenEnvVar));
  if (!token.ok()) return cotrain::ErrorExit(kProgram, token.status().message());
  o->token = std::move(*token);
  for (const auto& [address, hp] : learners) {
    if (!o->token.empty() && o->tls_ca_pem.empty() && !cotrain::IsLoopbackHost(hp.host)) {
      spdlog::warn("the token goes to {} in plaintext (no --tls-ca)", address);
    }
  }
  return -1;
}

// --metrics-addr: the registry with this process's info metric, served. -1 or the exit code.
int StartMetrics(const ActorFlags& f, cotrain::actor::ActorOptions* o,
                 cotrain::ProcessMetrics* metrics) {
  if (f.metrics_addr.empty()) return -1;
  cotrain::Result<cotrain::ProcessMetrics> m = cotrain::ServeProcessMetrics(
      f.metrics_addr, "cotrain_actor_info",
      "Always 1; the labels describe this actor process: its name (as the learner logs it) and "
      "the cotrain version.",
      {{"name", o->name}, {"version", cotrain::CotrainVersion()}});
  if (!m.ok()) {
    return cotrain::ErrorExit(kProgram, m.status().message(), cotrain::ExitCodeFor(m.status()));
  }
  *metrics = std::move(*m);
  o->metrics = metrics->registry.get();
  return -1;
}

int Main(int argc, char** argv) {
  cotrain::actor::ActorOptions o;
  ActorFlags f;
  CLI::App app{"cotrain-actor: samples episodes for a cotrain-learner"};
  AddFlags(&app, &o, &f);
  if (const int rc = cotrain::ParseCommandLine(app, argc, argv, kProgram); rc >= 0) return rc;
  std::vector<std::pair<std::string, cotrain::HostPort>> learners;
  if (const int rc = ResolveLearners(f, &o, &learners); rc >= 0) return rc;
  if (const int rc = LoadSecurity(app, f, learners, &o); rc >= 0) return rc;
  cotrain::ConfigureComputeThreads(f.threads);
  cotrain::ProcessMetrics metrics;
  if (const int rc = StartMetrics(f, &o, &metrics); rc >= 0) return rc;
  if (f.seed_opt->count() == 0) {
    // Actors started by hand without --seed must not all sample the same episodes.
    o.seed = cotrain::actor::DistinctSeed();
    spdlog::info("actor {}: no --seed given; using seed {} (pass --seed {} to repeat it)", o.name,
                 o.seed, o.seed);
  }
  o.stop = cotrain::InstallStopSignals();
  cotrain::actor::ActorStats stats;
  const int rc = cotrain::actor::RunActor(o, &stats);
  spdlog::info("actor exits {}: {} fragments, {} env steps sent, {} weight updates, {} sessions",
               rc, stats.fragments_sent, stats.steps_sent, stats.weight_updates, stats.sessions);
  const cotrain::CpuTimes cpu = cotrain::ProcessCpuTimes();
  spdlog::info("actor CPU time: {:.1f} s user + {:.1f} s system", cpu.user, cpu.system);
  return rc;
}

}  // namespace

int main(int argc, char** argv) {
  cotrain::ExitWithoutTeardown(cotrain::GuardedMain("cotrain-actor", Main, argc, argv));
}
