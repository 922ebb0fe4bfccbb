#include "learner/server/learner_run.h"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <deque>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <charconv>
#include <sstream>
#include <thread>

#include "common/nn/checkpoint_files.h"
#include "learner/co_trainer.h"
#include "learner/eval/periodic_evaluator.h"
#include "common/nn/frozen_policy.h"
#include "learner/learning_health.h"
#include "learner/metrics.h"
#include "learner/server/service.h"

namespace cotrain::server {
namespace {

using Clock = std::chrono::steady_clock;
namespace fs = std::filesystem;

std::string MakeRunId() {
  std::random_device rd;
  char buf[64];
  std::snprintf(buf, sizeof(buf), "run-%lld-%d-%04x",
                static_cast<long long>(std::chrono::duration_cast<std::chrono::seconds>(
                                           std::chrono::system_clock::now().time_since_epoch())
                                           .count()),
                static_cast<int>(getpid()), rd() & 0xffff);
  return buf;
}

// Counters that survive a restart with --resume (saved in each checkpoint's state.json "extra",
// atomically with the trainer's own counters).
struct PersistentState {
  int64_t iteration = 0;
  int64_t trained_steps = 0;
  int64_t dropped_steps = 0;
  int64_t dropped_fragments = 0;
  int64_t received_steps = 0;
  int64_t episodes = 0;      // finished episodes received (trained or dropped)
  int64_t elapsed_ms = 0;    // wall time of the earlier processes of this run, ms
};

CoTrainer::ExtraCounters ToExtra(const PersistentState& s, int64_t elapsed_ms) {
  return {{"dropped_steps", s.dropped_steps},
          {"dropped_fragments", s.dropped_fragments},
          {"received_steps", s.received_steps},
          {"episodes", s.episodes},
          {"elapsed_ms", elapsed_ms}};
}

PersistentState FromExtra(const CoTrainer::ExtraCounters& e) {
  auto get = [&](const char* k) {
    auto it = e.find(k);
    return it == e.end() ? int64_t{0} : std::max<int64_t>(0, it->second);
  };
  PersistentState s;
  s.dropped_steps = get("dropped_steps");
  s.dropped_fragments = get("dropped_fragments");
  s.received_steps = get("received_steps");
  s.episodes = get("episodes");
  s.elapsed_ms = get("elapsed_ms");
  return s;
}

// Keeps the header and the rows of metrics.csv up to `iteration` (the checkpoint resumed from):
// later rows describe iterations lost with the crash and are redone, so that the file stays one
// row per iteration, in order. Rewrites the file atomically; returns the number of rows removed.
Result<int> TrimMetrics(const fs::path& path, int64_t iteration) {
  std::error_code ec;
  if (!fs::exists(path, ec)) return 0;
  std::ifstream in(path);
  if (!in) return Internal("cannot read '" + path.string() + "'");
  std::string line, kept;
  int removed = 0;
  bool header = true;
  while (std::getline(in, line)) {
    if (header) {
      kept += line + "\n";
      header = false;
      continue;
    }
    long long it = -1;
    const auto [end, err] = std::from_chars(line.data(), line.data() + line.size(), it);
    // A row cut short by the crash (no full first cell or no newline) is dropped as well.
    if (err != std::errc() || end == line.data() + line.size() || *end != ',' || it > iteration ||
        in.eof()) {
      ++removed;
      continue;
    }
    kept += line + "\n";
  }
  in.close();
  if (removed == 0) return 0;
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    out << kept;
    out.close();
    if (!out) return Internal("cannot write '" + tmp.string() + "'");
  }
  fs::rename(tmp, path, ec);
  if (ec) return Internal("cannot rename '" + tmp.string() + "': " + ec.message());
  return removed;
}

// --resume: loads the newest checkpoint that is complete and loads; newer ones that are partial
// or corrupt are skipped with a warning. NotFound/DataLoss when none can be loaded.
Result<std::string> ResumeFrom(const std::string& run_dir, CoTrainer* trainer,
                               CoTrainer::ExtraCounters* extra) {
  const CheckpointScan scan = ScanCheckpoints(run_dir);
  for (const std::string& why : scan.skipped) spdlog::warn("--resume: skipping {}", why);
  std::string errors;
  for (const std::string& dir : scan.complete) {
    const Status st = trainer->LoadCheckpoint(dir, extra);
    if (st.ok()) return dir;
    if (st.code() == StatusCode::kFailedPrecondition) return st;  // another model: not a fault
    spdlog::warn("--resume: skipping {}: {}", dir, st.message());
    errors += "\n  " + st.message();
  }
  if (scan.complete.empty() && scan.skipped.empty()) {
    return NotFound("no checkpoint in '" + (fs::path(run_dir) / "checkpoints").string() +
                    "' to resume from (start without --resume for a new run)");
  }
  return DataLoss("no loadable checkpoint in '" + (fs::path(run_dir) / "checkpoints").string() +
                  "': " + std::to_string(scan.skipped.size()) + " partial or corrupt, " +
                  std::to_string(scan.complete.size()) + " failed to load" + errors);
}

}  // namespace

int RunLearner(const LearnerOptions& o, LearnerSummary* summary_out) {
  LearnerSummary summary;
  const Config& cfg = o.config;
  const auto start = Clock::now();
  if (const Status st = CheckListenPolicy(o.listen, o.security.tls(), !o.security.token.empty(),
                                          o.insecure);
      !st.ok()) {
    spdlog::error("{}", st.message());
    return 1;
  }
  std::error_code ec;
  fs::create_directories(o.run_dir, ec);
  if (ec) {
    spdlog::error("cannot create run dir {}: {}", o.run_dir, ec.message());
    return 1;
  }
  if (const Status st = CheckFrozenAgents(cfg); !st.ok()) {  // issue 9: the actors load it too
    spdlog::error("bad config: {}", st.message());
    return 2;
  }

  CoTrainer trainer(cfg);
  PersistentState state;
  if (o.resume) {
    CoTrainer::ExtraCounters extra;
    Result<std::string> from = ResumeFrom(o.run_dir, &trainer, &extra);
    if (!from.ok()) {
      spdlog::error("cannot resume: {}", from.status().message());
      return 1;
    }
    state = FromExtra(extra);
    spdlog::info("resumed from {} (iteration {}, {} env steps trained, version {}, {} steps "
                 "dropped for lag so far)",
                 *from, trainer.counters().iterations, trainer.counters().env_steps,
                 trainer.version(), state.dropped_steps);
    Result<int> trimmed =
        TrimMetrics(fs::path(o.run_dir) / "metrics.csv", trainer.counters().iterations);
    if (!trimmed.ok()) {
      spdlog::error("cannot resume: {}", trimmed.status().message());
      return 1;
    }
    if (*trimmed > 0) {
      spdlog::warn("--resume: removed {} metrics.csv rows of iterations after {} (lost with the "
                   "interrupted run; they are trained again)",
                   *trimmed, trainer.counters().iterations);
    }
  }
  const int64_t budget = cfg.train.total_steps;

  ServiceOptions so;
  so.config = cfg;
  so.run_id = MakeRunId();
  so.queue_capacity = static_cast<size_t>(cfg.service.rollout_queue_fragments);
  so.token = o.security.token;
  LearnerService service(so);
  service.PublishWeights(trainer.Weights());
  int port = 0;
  std::unique_ptr<grpc::Server> server =
      StartServer(&service, o.listen, cfg.service.max_message_mb, &port, &o.security);
  if (!server || port == 0) {
    spdlog::error("cannot listen on {}", o.listen);
    return 1;
  }
  spdlog::info("transport: {}, {}", o.security.tls() ? "TLS" : "plaintext",
               o.security.token.empty() ? "no token" : "token required");
  std::unique_ptr<grpc::Server> health_server;
  if (!o.health_addr.empty()) {
    int health_port = 0;
    health_server = StartHealthServer(o.health_addr, &health_port);
    if (!health_server || health_port == 0) {
      spdlog::error("cannot serve health on --health-addr {}", o.health_addr);
      server->Shutdown();
      server->Wait();
      return 1;
    }
    spdlog::info("health service (plaintext, no token) on {} (port {})", o.health_addr, health_port);
  }
  spdlog::info("learner {} listening on {} (port {}), budget {} env steps, batch {}, {} mode", so.run_id,
               o.listen, port, budget, cfg.ppo.train_batch_size,
               cfg.service.sync ? "sync (on-policy)"
                                : "async, max policy lag " + std::to_string(cfg.service.max_policy_lag));
  if (o.on_listening) o.on_listening(port);

  // Iterations and trained steps are the trainer's counters (persisted in its checkpoints).
  state.iteration = trainer.counters().iterations;
  state.trained_steps = trainer.counters().env_steps;
  MetricsWriter metrics;
  if (!o.resume) fs::remove(fs::path(o.run_dir) / "metrics.csv", ec);
  if (const Status st = metrics.Open(o.run_dir); !st.ok()) {
    spdlog::error("cannot open metrics: {}", st.message());
    return 1;
  }
  const int max_lag = cfg.service.sync ? 0 : cfg.service.max_policy_lag;
  std::vector<Fragment> batch;
  int64_t batch_steps = 0;
  EpisodeWindow window;
  PeriodicEvaluator evaluator(cfg);
  LearningHealth learning_health(cfg);
  int64_t& episodes_total = state.episodes;
  // Lag statistics of the fragments of the current batch.
  int64_t lag_sum = 0, lag_n = 0, lag_max = 0;
  auto last_report = Clock::now();
  int64_t last_received = 0;
  std::string stop_reason;

  // Wall time of the whole run, over resumes, ms.
  auto run_elapsed_ms = [&] {
    return state.elapsed_ms +
           std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - start).count();
  };
  auto checkpoint = [&]() -> bool {
    const Status st = trainer.SaveCheckpoint(o.run_dir, ToExtra(state, run_elapsed_ms()));
    if (!st.ok()) {
      spdlog::error("checkpoint failed: {}", st.message());
      return false;
    }
    return true;
  };

  while (true) {
    if (o.stop != nullptr && o.stop->load()) {
      stop_reason = "learner interrupted";
      break;
    }
    if (state.trained_steps >= budget) {
      stop_reason = "step budget reached";
      summary.budget_reached = true;
      break;
    }
    QueuedFragment q;
    if (!service.PopFragment(&q, std::chrono::milliseconds(100))) continue;
    const int64_t steps = q.fragment.env_steps();
    state.received_steps += steps;
    summary.steps_received += steps;
    summary.fragments_received++;
    for (const EpisodeStats& e : q.fragment.episodes) {
      window.Add(e);
      episodes_total++;
    }
    const int64_t lag = trainer.version() - q.fragment.policy_version;
    if (lag > max_lag) {
      service.Ack(q.actor_id, q.sequence);
      state.dropped_fragments++;
      state.dropped_steps += steps;
      summary.fragments_dropped_lag++;
      summary.steps_dropped_lag += steps;
      continue;
    }
    lag_sum += lag;
    lag_n++;
    lag_max = std::max(lag_max, lag);
    batch.push_back(std::move(q.fragment));
    batch_steps += steps;
    if (batch_steps < cfg.ppo.train_batch_size) {
      service.Ack(q.actor_id, q.sequence);
      continue;
    }

    // --- one training iteration ---
    const TrainReport r = trainer.Train(batch);
    if (o.debug_train_delay_ms > 0) {  // testing only: a slow learner
      std::this_thread::sleep_for(std::chrono::milliseconds(o.debug_train_delay_ms));
    }
    state.iteration = trainer.counters().iterations;
    state.trained_steps = trainer.counters().env_steps;
    summary.iterations++;
    summary.fragments_trained += static_cast<int64_t>(batch.size());
    summary.steps_trained += batch_steps;
    service.PublishWeights(trainer.Weights());
    service.Ack(q.actor_id, q.sequence);  // after the weights: its next fragment uses them

    const auto now = Clock::now();
    const double dt = std::chrono::duration<double>(now - last_report).count();
    const double elapsed = std::chrono::duration<double>(now - start).count();
    const auto& c = service.counters();
    const int64_t received = c.steps_received.load();
    MetricsRow row;
    row.iteration = state.iteration;
    row.env_steps = state.trained_steps;
    row.total_steps = budget;
    row.elapsed_s = static_cast<double>(run_elapsed_ms()) / 1000.0;  // over resumes
    row.steps_per_s = summary.steps_trained / std::max(elapsed, 1e-9);  // trained, since start
    row.version = r.version;
    row.episodes = episodes_total;
    window.Fill(&row);
    row.train_seconds = r.seconds;
    for (int a = 0; a < kNumAgents; ++a) row.agents[a] = r.agents[a];
    for (const std::string& w : learning_health.Update(row.iteration, r.agents, r.trained)) {
      spdlog::warn("{}", w);
    }
    row.extra = {
        {"sampled_sps", (received - last_received) / std::max(dt, 1e-9)},
        {"trained_sps", batch_steps / std::max(dt, 1e-9)},
        {"lag_mean", lag_n ? double(lag_sum) / lag_n : 0.0},
        {"lag_max", double(lag_max)},
        {"dropped_fragments", double(state.dropped_fragments)},
        {"dropped_steps", double(state.dropped_steps)},
        {"refused", double(c.fragments_refused.load() + c.hellos_refused.load())},
        {"sessions", double(service.NumSessions())},
        {"sessions_lost", double(c.sessions_lost.load())},
        {"queue", double(service.QueueSize())},
    };
    AddPoolColumns(trainer, r, &row);
    if (const Status st = evaluator.Update(row.iteration, trainer, &row); !st.ok()) {
      spdlog::warn("evaluation skipped: {}", st.message());
    }
    last_report = now;
    last_received = received;
    if (!o.quiet) {
      std::printf("%s\n", MetricsWriter::FormatProgress(row).c_str());
      std::fflush(stdout);
    }
    if (const Status st = metrics.Append(row); !st.ok()) spdlog::warn("metrics: {}", st.message());

    batch.clear();
    batch_steps = 0;
    lag_sum = lag_n = lag_max = 0;
    if (state.iteration % cfg.train.checkpoint_every == 0) checkpoint();
  }

  // --- the end: checkpoint, export, stop the actors ---
  summary.fragments_unused += static_cast<int64_t>(batch.size());
  summary.steps_unused += batch_steps;
  service.BeginStop(stop_reason);
  bool ok = checkpoint();
  if (summary.budget_reached) {
    const std::string out = (fs::path(o.run_dir) / "export").string();
    const Status st = trainer.Export(out);
    if (st.ok()) {
      summary.exported = true;
      // A frozen agent is not exported (CoTrainer::Export).
      spdlog::info("exported {}/{}", out, ExportedPolicyFiles(cfg));
    } else {
      spdlog::error("export failed: {}", st.message());
      ok = false;
    }
  }
  const auto grace_end = Clock::now() + std::chrono::duration<double>(o.stop_grace_s);
  while (!service.AllActorsStopped() && Clock::now() < grace_end)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(500));
  server->Wait();
  if (health_server) {
    health_server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(100));
    health_server->Wait();
  }

  const auto& c = service.counters();
  summary.version = trainer.version();
  summary.fragments_refused = c.fragments_refused.load();
  summary.fragments_queued = c.fragments_received.load();
  summary.fragments_discarded = c.fragments_discarded.load();
  summary.sessions_lost = c.sessions_lost.load();
  summary.sessions_ended_early = c.sessions_ended_early.load();
  summary.total_trained_steps = state.trained_steps;
  summary.calls_unauthenticated = c.calls_unauthenticated.load();
  summary.hellos_after_stop = c.hellos_after_stop.load();
  if (summary.calls_unauthenticated > 0 || summary.hellos_after_stop > 0) {
    spdlog::info("refused {} calls without the right token; told {} late actors the run had finished",
                 summary.calls_unauthenticated, summary.hellos_after_stop);
  }
  const double elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  spdlog::info(
      "learner done ({}): {} iterations, version {}, {} env steps trained in {:.1f} s ({:.0f}/s); "
      "received {} fragments / {} steps: trained {}, dropped for policy lag {} ({} steps), unused "
      "at the end {} ({} steps); {} fragments discarded from the queue at the stop; refused {} "
      "messages; {} actor sessions ended before the stop, {} broken (each loses at most its one "
      "unacknowledged fragment in flight)",
      stop_reason, summary.iterations, summary.version, summary.steps_trained, elapsed,
      summary.steps_trained / std::max(elapsed, 1e-9), summary.fragments_received,
      summary.steps_received, summary.fragments_trained, summary.fragments_dropped_lag,
      summary.steps_dropped_lag, summary.fragments_unused, summary.steps_unused,
      summary.fragments_discarded, summary.fragments_refused + c.hellos_refused.load(), summary.sessions_ended_early,
      summary.sessions_lost);
  if (summary_out) *summary_out = summary;
  return ok ? 0 : 1;
}

}  // namespace cotrain::server
