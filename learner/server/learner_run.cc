#include "learner/server/learner_run.h"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <random>
#include <thread>

#include "common/nn/frozen_policy.h"
#include "common/util/atomic_file.h"
#include "common/util/main_guard.h"
#include "common/util/metrics_exporter.h"
#include "learner/metrics.h"
#include "learner/server/service.h"
#include "learner/training_driver.h"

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

// RUN_DIR/BUDGET_REACHED: written by every rank (ranks r > 0 keep no other file) once the group
// has stopped at the step budget and, on rank 0, checkpointed and exported; removed at start, so
// it never outlives the run that wrote it. docker/learner-entrypoint.sh turns it into DONE.
constexpr char kBudgetMarker[] = "BUDGET_REACHED";

Status WriteBudgetMarker(const std::string& run_dir, int rank, int world_size, int64_t iterations,
                         int64_t env_steps) {
  const auto now = std::chrono::system_clock::to_time_t(std::chrono::system_clock::now());
  char when[32] = {0};
  std::tm tm{};
  gmtime_r(&now, &tm);
  std::strftime(when, sizeof(when), "%Y-%m-%dT%H:%M:%SZ", &tm);
  // Ranks started by hand may share one run dir: the last rank's line wins (each says the same).
  return WriteFileAtomically((fs::path(run_dir) / kBudgetMarker).string(),
                             "rank " + std::to_string(rank) + " of " + std::to_string(world_size) +
                                 ", iteration " + std::to_string(iterations) + ", env_steps " +
                                 std::to_string(env_steps) + ", " + when + "\n");
}

// Batches from the actors: fragments off the service's queue until train_batch_size env steps
// are together, those acted by weights more than service.max_policy_lag versions old dropped (0
// in sync mode). Each fragment is acknowledged once the trainer is done with it: at once when it
// is dropped or waits for more, after the new weights are published when it completed a batch.
// With idle_limit_s > 0 (learner ranks: the other ranks wait for this one's batch in every update)
// a batch that gets no fragment at all for that long ends the run with failure() set.
class ServiceBatchSource : public BatchSource {
 public:
  ServiceBatchSource(LearnerService* service, const Config& config, const std::atomic<bool>* stop,
                     LearnerSummary* summary, int rank, double idle_limit_s)
      : service_(service),
        batch_steps_(config.ppo.train_batch_size),
        max_lag_(config.service.sync ? 0 : config.service.max_policy_lag),
        stop_(stop),
        summary_(summary),
        rank_(rank),
        idle_limit_s_(idle_limit_s) {}

  // Why Next() returned false when that was not a stop: no fragment within idle_limit_s.
  Status Failure() const override { return failure_; }

  Status Begin(const CoTrainer& trainer) override {
    service_->PublishWeights(trainer.Weights());
    return OkStatus();
  }

  bool Next(int64_t version, TrainBatch* batch) override {
    const auto start = Clock::now();
    auto last_fragment = start;
    lag_sum_ = lag_n_ = lag_max_ = 0;
    while (true) {
      const bool idle =
          idle_limit_s_ > 0 &&
          std::chrono::duration<double>(Clock::now() - last_fragment).count() > idle_limit_s_;
      if (idle) {
        failure_ = Unavailable(
            "learner rank " + std::to_string(rank_) + ": no fragment from any actor for " +
            std::to_string(static_cast<int>(idle_limit_s_)) +
            " s (3/4 of --group-timeout) while the other learner ranks wait for this rank's batch "
            "(" +
            std::to_string(service_->NumRegisteredActors()) +
            " actors registered): every rank needs actors of its own; start them, then resume "
            "every rank with --resume");
      }
      if (idle || (stop_ != nullptr && stop_->load())) {
        summary_->fragments_unused += static_cast<int64_t>(batch->fragments.size());
        summary_->steps_unused += batch->steps;
        return false;
      }
      QueuedFragment q;
      if (!service_->PopFragment(&q, std::chrono::milliseconds(100))) continue;
      last_fragment = Clock::now();
      const int64_t steps = q.fragment.env_steps();
      received_steps_ += steps;
      summary_->steps_received += steps;
      summary_->fragments_received++;
      batch->episodes.insert(batch->episodes.end(), q.fragment.episodes.begin(),
                             q.fragment.episodes.end());
      const int64_t lag = version - q.fragment.policy_version;
      if (lag > max_lag_) {
        service_->Ack(q.actor_id, q.sequence);
        dropped_fragments_++;
        dropped_steps_ += steps;
        summary_->fragments_dropped_lag++;
        summary_->steps_dropped_lag += steps;
        continue;
      }
      lag_sum_ += lag;
      lag_n_++;
      lag_max_ = std::max(lag_max_, lag);
      batch->fragments.push_back(std::move(q.fragment));
      batch->steps += steps;
      if (batch->steps < batch_steps_) {
        service_->Ack(q.actor_id, q.sequence);
        continue;
      }
      pending_ack_ = {q.actor_id, q.sequence};
      summary_->fragments_trained += static_cast<int64_t>(batch->fragments.size());
      summary_->steps_trained += batch->steps;
      batch->wait_seconds = std::chrono::duration<double>(Clock::now() - start).count();
      return true;
    }
  }

  Status Publish(const PolicyWeights& weights) override {
    service_->PublishWeights(weights);
    // After the weights: the actor's next fragment uses them.
    service_->Ack(pending_ack_.first, pending_ack_.second);
    return OkStatus();
  }

  SourceStats Stats() override {
    const auto now = Clock::now();
    const ServiceCounters& c = service_->counters();
    const int64_t received = c.steps_received.load();
    const double dt = std::chrono::duration<double>(now - last_stats_).count();
    SourceStats s;
    s.sampled_sps = static_cast<double>(received - last_received_) / std::max(dt, 1e-9);
    s.lag_mean = lag_n_ ? static_cast<double>(lag_sum_) / static_cast<double>(lag_n_) : 0.0;
    s.lag_max = static_cast<double>(lag_max_);
    s.dropped_fragments = static_cast<double>(dropped_fragments_);
    s.dropped_steps = static_cast<double>(dropped_steps_);
    s.refused = static_cast<double>(c.fragments_refused.load() + c.hellos_refused.load());
    s.sessions = static_cast<double>(service_->NumSessions());
    s.sessions_lost = static_cast<double>(c.sessions_lost.load());
    s.queue = static_cast<double>(service_->QueueSize());
    last_stats_ = now;
    last_received_ = received;
    return s;
  }

  void SaveCounters(RunCounters* c) const override {
    c->dropped_steps = dropped_steps_;
    c->dropped_fragments = dropped_fragments_;
    c->received_steps = received_steps_;
  }
  void RestoreCounters(const RunCounters& c) override {
    dropped_steps_ = c.dropped_steps;
    dropped_fragments_ = c.dropped_fragments;
    received_steps_ = c.received_steps;
  }
  int64_t dropped_steps() const { return dropped_steps_; }

 private:
  LearnerService* service_;
  int64_t batch_steps_;
  int64_t max_lag_;
  const std::atomic<bool>* stop_;
  LearnerSummary* summary_;
  int rank_;
  double idle_limit_s_;
  Status failure_;
  std::pair<std::string, uint64_t> pending_ack_;
  // Over the whole run (restored on resume).
  int64_t dropped_steps_ = 0, dropped_fragments_ = 0, received_steps_ = 0;
  // Of the current batch.
  int64_t lag_sum_ = 0, lag_n_ = 0, lag_max_ = 0;
  Clock::time_point last_stats_ = Clock::now();
  int64_t last_received_ = 0;
};

DriverOptions MakeDriverOptions(const LearnerOptions& o, LearnerGroup* group) {
  DriverOptions d;
  d.group = group;
  d.verify_every = o.verify_every;
  d.run_dir = o.run_dir;
  d.resume = o.resume;
  d.quiet = o.quiet;
  d.stop = o.stop;
  d.delay_after_iteration_ms = o.debug_train_delay_ms;
  d.progress = [](const std::string& line) {
    std::printf("%s\n", line.c_str());
    std::fflush(stdout);
  };
  d.info = [](const std::string& line) { spdlog::info("{}", line); };
  d.warn = [](const std::string& line) { spdlog::warn("{}", line); };
  d.error = [](const std::string& line) { spdlog::error("{}", line); };
  return d;
}

// The service's figures, read when scraped (docs/metrics.md): counters since this process
// started, and gauges of now.
void CollectServiceMetrics(const LearnerService& service,
                           std::vector<prometheus::MetricFamily>* out) {
  using prometheus::MetricType;
  const ServiceCounters& c = service.counters();
  const auto counter = [&](const char* name, const char* help, const std::atomic<int64_t>& v) {
    AddSample(&AddFamily(out, name, help, MetricType::Counter), static_cast<double>(v.load()));
  };
  const auto gauge = [&](const char* name, const char* help, size_t v) {
    AddSample(&AddFamily(out, name, help, MetricType::Gauge), static_cast<double>(v));
  };
  counter("cotrain_learner_env_steps_received_total",
          "Env steps of the fragments accepted from the actors (rate(): the sampling rate).",
          c.steps_received);
  counter("cotrain_learner_fragments_received_total",
          "Fragments accepted from the actors and queued.", c.fragments_received);
  counter("cotrain_learner_fragments_refused_total",
          "Fragments refused by validation (each ended its session).", c.fragments_refused);
  counter("cotrain_learner_fragments_missing_total",
          "Fragments missing inside a session (gaps in the sequence numbers).", c.sequence_gaps);
  counter("cotrain_learner_hellos_total", "Hello calls accepted.", c.hellos);
  counter("cotrain_learner_hellos_refused_total", "Hello calls refused (protocol, shapes).",
          c.hellos_refused);
  counter("cotrain_learner_calls_unauthenticated_total",
          "Hello and Session calls refused for a missing or wrong token.", c.calls_unauthenticated);
  counter("cotrain_learner_sessions_opened_total", "Session streams opened by actors.",
          c.sessions_opened);
  counter("cotrain_learner_sessions_lost_total",
          "Session streams cancelled or broken (actor killed, network).", c.sessions_lost);
  counter("cotrain_learner_backpressure_waits_total",
          "Times a session stopped reading because the rollout queue was full.",
          c.backpressure_waits);
  gauge("cotrain_learner_sessions", "Session streams open now.", service.NumSessions());
  gauge("cotrain_learner_actors_registered", "Actors registered by Hello in this process.",
        service.NumRegisteredActors());
  gauge("cotrain_learner_queue_fragments", "Fragments waiting in the rollout queue now.",
        service.QueueSize());
}

// Serves until every actor of this run has had its Stop (or the grace period ends), then shuts
// the servers down.
void StopServing(LearnerService* service, grpc::Server* server, grpc::Server* health_server,
                 double grace_s) {
  const auto grace_end = Clock::now() + std::chrono::duration<double>(grace_s);
  while (!service->AllActorsStopped() && Clock::now() < grace_end) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(500));
  server->Wait();
  if (health_server) {
    health_server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(100));
    health_server->Wait();
  }
}

void LogSummary(const LearnerSummary& s, const ServiceCounters& c, const std::string& reason,
                double elapsed) {
  if (s.calls_unauthenticated > 0 || s.hellos_after_stop > 0) {
    spdlog::info(
        "refused {} calls without the right token; told {} late actors the run had finished",
        s.calls_unauthenticated, s.hellos_after_stop);
  }
  spdlog::info(
      "learner done ({}): {} iterations, version {}, {} env steps trained in {:.1f} s ({:.0f}/s); "
      "received {} fragments / {} steps: trained {}, dropped for policy lag {} ({} steps), unused "
      "at the end {} ({} steps); {} fragments discarded from the queue at the stop; refused {} "
      "messages; {} actor sessions ended before the stop, {} broken (each loses at most its one "
      "unacknowledged fragment in flight)",
      reason, s.iterations, s.version, s.steps_trained, elapsed,
      static_cast<double>(s.steps_trained) / std::max(elapsed, 1e-9), s.fragments_received,
      s.steps_received, s.fragments_trained, s.fragments_dropped_lag, s.steps_dropped_lag,
      s.fragments_unused, s.steps_unused, s.fragments_discarded,
      s.fragments_refused + c.hellos_refused.load(), s.sessions_ended_early, s.sessions_lost);
}

// One learner process's run in four steps: Start, Serve (each returns 0 or the exit code to stop
// with), Train, then StopServing and Summarize. Members are declared in the order they are built:
// the metrics server (which reads the service on every scrape) after the service, the driver (whose
// trainer uses the group) after the group, so that each is destroyed before what it uses.
class LearnerRun {
 public:
  explicit LearnerRun(const LearnerOptions& o) : o_(o), cfg_(o.config), start_(Clock::now()) {}

  int Run(LearnerSummary* summary_out) {
    int code = Start();
    if (code == 0) code = Serve();
    if (code == 0) {
      code = Train() ? 0 : 1;
      StopServing(service_.get(), server_.get(), health_server_.get(), o_.stop_grace_s);
      Summarize();
    }
    if (summary_out) *summary_out = summary_;
    return code;
  }

 private:
  // Checks the listen rule, prepares the run dir, starts the metrics server, meets the other
  // ranks and starts (or resumes) the training driver.
  int Start() {
    if (const Status st = wire::CheckListenPolicy(o_.listen, o_.security.tls(),
                                                  !o_.security.token.empty(), o_.insecure);
        !st.ok()) {
      spdlog::error("{}", st.message());
      return 1;
    }
    std::error_code ec;
    fs::create_directories(o_.run_dir, ec);
    if (ec) {
      spdlog::error("cannot create run dir {}: {}", o_.run_dir, ec.message());
      return 1;
    }
    // A marker left by an earlier run in this directory (raised budget, --resume) is not this
    // run's.
    fs::remove(fs::path(o_.run_dir) / kBudgetMarker, ec);
    if (ec) {
      spdlog::error("cannot remove {}/{}: {}", o_.run_dir, kBudgetMarker, ec.message());
      return 1;
    }
    if (const Status st = CheckFrozenAgents(cfg_); !st.ok()) {  // the actors load them too
      spdlog::error("bad config: {}", st.message());
      return 2;
    }
    ServiceOptions so;
    so.config = cfg_;
    so.run_id = run_id_ = MakeRunId();
    so.queue_capacity = static_cast<size_t>(cfg_.service.rollout_queue_fragments);
    so.token = o_.security.token;
    service_ = std::make_unique<LearnerService>(so);
    // Before the group meets, so that a rank waiting at the rendezvous can be scraped already.
    if (const int code = StartMetrics(so.run_id); code != 0) return code;
    source_ = std::make_unique<ServiceBatchSource>(
        service_.get(), cfg_, o_.stop, &summary_, o_.group.rank,
        // Shorter than the others' wait for this rank in the next exchange, so that they hear
        // this rank's stop, not a timeout.
        o_.group.world_size > 1 ? 0.75 * o_.group.timeout_s : 0.0);
    if (o_.group.world_size > 1) {
      spdlog::info("learner rank {} of {}: meeting the other ranks at {}", o_.group.rank,
                   o_.group.world_size, o_.group.rendezvous);
      Result<std::unique_ptr<LearnerGroup>> g = ConnectLearnerGroup(o_.group);
      if (!g.ok()) {
        spdlog::error("{}", g.status().message());
        return ExitCodeFor(g.status());
      }
      group_ = std::move(*g);
      spdlog::info("learner rank {} of {}: group connected", o_.group.rank, o_.group.world_size);
    }
    DriverOptions driver_options = MakeDriverOptions(o_, group_.get());
    if (learner_metrics_) {
      driver_options.on_row = [m = learner_metrics_.get()](const MetricsRow& row) {
        m->Publish(row);
      };
    }
    driver_ = std::make_unique<TrainingDriver>(cfg_, std::move(driver_options));
    if (const Status st = driver_->Start(source_.get()); !st.ok()) {
      spdlog::error("cannot {}: {}", o_.resume ? "resume" : "start", st.message());
      return 1;
    }
    if (o_.resume) {
      spdlog::info("{} env steps dropped for lag so far", source_->dropped_steps());
    }
    LogPinning();
    return 0;
  }

  // --metrics-addr: the registry with this process's info metric and the learner's metrics,
  // served with the service's figures (read on every scrape).
  int StartMetrics(const std::string& run_id) {
    if (o_.metrics_addr.empty()) return 0;
    const LearnerService* service = service_.get();
    Result<ProcessMetrics> m = ServeProcessMetrics(
        o_.metrics_addr, "cotrain_learner_info",
        "Always 1; the labels describe this learner process: its rank in the group (0 keeps the "
        "run's files), the group's size, the cotrain version and the run id of this process.",
        {{"rank", std::to_string(o_.group.rank)},
         {"world_size", std::to_string(o_.group.world_size)},
         {"version", CotrainVersion()},
         {"run_id", run_id}},
        {std::make_shared<CallbackCollector>([service](std::vector<prometheus::MetricFamily>* out) {
          CollectServiceMetrics(*service, out);
        })});
    if (!m.ok()) {
      spdlog::error("{}", m.status().message());
      return ExitCodeFor(m.status());
    }
    metrics_ = std::move(*m);
    learner_metrics_ = std::make_unique<LearnerMetrics>(metrics_.registry.get());
    if (o_.on_metrics_listening) o_.on_metrics_listening(metrics_.server->port());
    return 0;
  }

  void LogPinning() const {
    if (const int cpu = driver_->trainer().pinned_cpu(); cpu >= 0) {
      spdlog::info(
          "learner rank {} of {}: in each update, the thread of the agent still training runs on "
          "CPU {} once the other agent is done (--rank-cpu)",
          o_.group.rank, o_.group.world_size, cpu);
    } else if (group_ && o_.group.cpu >= 0) {
      spdlog::warn(
          "learner rank {} of {}: --rank-cpu {} does nothing with train.num_threads {}: the "
          "thread whose agent is done first computes half of the other agent's minibatches",
          o_.group.rank, o_.group.world_size, o_.group.cpu, cfg_.train.num_threads);
    }
  }

  // Opens the gRPC port (and the health port), writes --port-file and waits for
  // --wait-for-actors. On a failure it stops what it started.
  int Serve() {
    server_ =
        StartServer(service_.get(), o_.listen, cfg_.service.max_message_mb, &port_, &o_.security);
    if (!server_ || port_ == 0) {
      spdlog::error("cannot listen on {}", o_.listen);
      return 1;
    }
    spdlog::info("transport: {}, {}", o_.security.tls() ? "TLS" : "plaintext",
                 o_.security.token.empty() ? "no token" : "token required");
    if (!o_.health_addr.empty()) {
      int health_port = 0;
      health_server_ = StartHealthServer(o_.health_addr, &health_port);
      if (!health_server_ || health_port == 0) {
        spdlog::error("cannot serve health on --health-addr {}", o_.health_addr);
        server_->Shutdown();
        server_->Wait();
        return 1;
      }
      spdlog::info("health service (plaintext, no token) on {} (port {})", o_.health_addr,
                   health_port);
    }
    spdlog::info("learner {} listening on {} (port {}), budget {} env steps, batch {}, {} mode",
                 run_id_, o_.listen, port_, cfg_.train.total_steps, cfg_.ppo.train_batch_size,
                 cfg_.service.sync
                     ? "sync (on-policy)"
                     : "async, max policy lag " + std::to_string(cfg_.service.max_policy_lag));
    if (o_.on_listening) o_.on_listening(port_);
    if (!o_.port_file.empty()) {
      if (const Status st = WriteFileAtomically(o_.port_file, std::to_string(port_) + "\n");
          !st.ok()) {
        spdlog::error("cannot write --port-file {}: {}", o_.port_file, st.message());
        service_->BeginStop("error");
        StopServing(service_.get(), server_.get(), health_server_.get(), 0.0);
        return 1;
      }
    }
    if (o_.wait_for_actors > 0) {
      spdlog::info("waiting for {} actors to register before training", o_.wait_for_actors);
      while (service_->NumRegisteredActors() < static_cast<size_t>(o_.wait_for_actors) &&
             !(o_.stop != nullptr && o_.stop->load())) {
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
      }
    }
    return 0;
  }

  // Trains to the budget, a stop or an error; then checkpoints, exports and writes the budget
  // marker. False on any error (logged).
  bool Train() {
    bool ok = true;
    if (const Status st = driver_->Run(source_.get()); !st.ok()) {
      spdlog::error("training stopped: {}", st.message());
      ok = false;
    }
    summary_.budget_reached = driver_->budget_reached();
    reason_ = !ok                          ? "error"
              : driver_->budget_reached()  ? "step budget reached"
              : driver_->stopped_by_peer() ? "another learner rank stopped"
                                           : "learner interrupted";
    service_->BeginStop(reason_);
    if (const Status st = driver_->Finish(source_.get()); !st.ok()) {
      spdlog::error("{}", st.message());
      ok = false;
    } else if (driver_->exported()) {
      // A frozen agent is not exported (CoTrainer::Export).
      spdlog::info("exported {}/{}", driver_->export_dir(), ExportedPolicyFiles(cfg_));
    }
    summary_.exported = driver_->exported();
    if (ok && driver_->budget_reached()) {
      const int rank = group_ ? o_.group.rank : 0, world = group_ ? o_.group.world_size : 1;
      if (const Status st =
              WriteBudgetMarker(o_.run_dir, rank, world, driver_->trainer().counters().iterations,
                                driver_->trainer().counters().env_steps);
          !st.ok()) {
        spdlog::error("step budget reached, but {} (docker/learner-entrypoint.sh would retrain)",
                      st.message());
        ok = false;
      }
    }
    return ok;
  }

  // The summary of a run that served: LearnerSummary and the closing log lines.
  void Summarize() {
    const ServiceCounters& c = service_->counters();
    const CoTrainer& t = driver_->trainer();
    summary_.iterations = driver_->iterations_run();
    summary_.version = t.version();
    summary_.fragments_refused = c.fragments_refused.load();
    summary_.fragments_queued = c.fragments_received.load();
    summary_.fragments_discarded = c.fragments_discarded.load();
    summary_.sessions_lost = c.sessions_lost.load();
    summary_.sessions_ended_early = c.sessions_ended_early.load();
    summary_.total_trained_steps = t.counters().env_steps;
    summary_.calls_unauthenticated = c.calls_unauthenticated.load();
    summary_.hellos_after_stop = c.hellos_after_stop.load();
    LogSummary(summary_, c, reason_, std::chrono::duration<double>(Clock::now() - start_).count());
    int64_t helped[kNumAgents], halves[kNumAgents];
    for (int a = 0; a < kNumAgents; ++a) {
      const HelpSlot& h = t.learner(static_cast<AgentId>(a)).help_slot();
      helped[a] = h.run_by_helper();
      halves[a] = helped[a] + h.run_by_owner();
    }
    if (cfg_.train.num_threads >= 2 && halves[0] + halves[1] > 0) {  // none: minibatches < 256
      spdlog::info(
          "minibatch halves computed by the other agent's thread: observer {} of {}, target {} "
          "of {}",
          helped[0], halves[0], helped[1], halves[1]);
    }
    if (!group_) return;
    spdlog::info("learner rank {} of {}: {:.2f} s in the group's collectives, {:.2f} s training",
                 o_.group.rank, o_.group.world_size, driver_->allreduce_seconds(),
                 driver_->train_seconds());
    if (t.pinned_cpu() >= 0) {
      spdlog::info(
          "learner rank {} of {}: {} of {} updates moved their last agent's thread to CPU {}",
          o_.group.rank, o_.group.world_size, t.pinned_updates(), summary_.iterations,
          t.pinned_cpu());
    }
    if (!t.pin_error().ok()) {
      spdlog::warn("learner rank {} of {}: --rank-cpu {}: {} (the updates ran where they were)",
                   o_.group.rank, o_.group.world_size, o_.group.cpu, t.pin_error().message());
    }
  }

  const LearnerOptions& o_;
  const Config& cfg_;
  const Clock::time_point start_;
  LearnerSummary summary_;
  std::unique_ptr<LearnerService> service_;
  ProcessMetrics metrics_;                           // the server reads service_ on every scrape
  std::unique_ptr<LearnerMetrics> learner_metrics_;  // in metrics_.registry
  std::unique_ptr<ServiceBatchSource> source_;
  std::unique_ptr<LearnerGroup> group_;
  std::unique_ptr<TrainingDriver> driver_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<grpc::Server> health_server_;
  int port_ = 0;
  std::string run_id_;
  std::string reason_;  // why the service stops, set by Train()
};

}  // namespace

int RunLearner(const LearnerOptions& o, LearnerSummary* summary_out) {
  LearnerRun run(o);
  return run.Run(summary_out);
}

}  // namespace cotrain::server
