#include "actor/client/actor_client.h"

#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <chrono>
#include <functional>
#include <memory>
#include <optional>

#include "actor/client/learner_connection.h"
#include "actor/client/session_stream.h"
#include "actor/sampler.h"
#include "common/config/config.h"
#include "common/util/metrics_exporter.h"
#include "cotrain/v1/learner.grpc.pb.h"
#include "proto/wire/convert.h"
#include "proto/wire/protocol.h"
#include "proto/wire/security.h"

namespace cotrain::actor {
namespace {

using Clock = std::chrono::steady_clock;
namespace v1 = cotrain::v1;

// How a session ended. Only kBroken sends the actor back to Hello; the others end it.
enum class SessionEnd { kStop, kLocalStop, kBroken, kRefused, kUnauthenticated };

int ExitCodeOf(SessionEnd end) {
  switch (end) {
    case SessionEnd::kRefused:
      return kExitRefused;
    case SessionEnd::kUnauthenticated:
      return kExitUnauthenticated;
    case SessionEnd::kStop:
    case SessionEnd::kLocalStop:
    case SessionEnd::kBroken:
      break;
  }
  return kExitOk;
}

class Actor {
 public:
  Actor(const ActorOptions& o, ActorStats* stats)
      : o_(WithName(o)), stats_(stats), connection_(o_) {}

  // Hello, then one session, again after every broken session; returns the process exit code.
  int Run() {
    while (true) {
      v1::HelloReply reply;
      if (const std::optional<int> code = connection_.Connect(&reply)) return *code;
      if (!reply.finished_reason().empty()) {
        spdlog::info("actor {}: the learner's run has finished ({}); exiting", o_.name,
                     reply.finished_reason());
        return kExitOk;
      }
      if (const Status ready = Prepare(reply); !ready.ok()) {
        spdlog::error("actor {}: cannot use the learner's config: {}", o_.name, ready.message());
        return kExitRefused;
      }
      const SessionEnd end = Session(reply);
      if (end != SessionEnd::kBroken) return ExitCodeOf(end);
      connection_.AfterBrokenSession();
    }
  }

 private:
  static ActorOptions WithName(ActorOptions o) {
    if (o.name.empty()) o.name = DefaultActorName();
    return o;
  }

  // Publishes the running totals (o_.metrics); `connected` whether a session is open;
  // `sample_seconds` >= 0: the sampling time of a fragment just sent.
  void PublishMetrics(bool connected, double sample_seconds = -1) {
    if (o_.metrics == nullptr) return;
    prometheus::Registry& r = *o_.metrics;
    const auto gauge = [&](const char* name, const char* help) -> prometheus::Gauge& {
      return prometheus::BuildGauge().Name(name).Help(help).Register(r).Add({});
    };
    const auto counter = [&](const char* name, const char* help, int64_t total) {
      SetCounterTotal(prometheus::BuildCounter().Name(name).Help(help).Register(r).Add({}),
                      static_cast<double>(total));
    };
    gauge("cotrain_actor_connected", "1 while a session with a learner is open.")
        .Set(connected ? 1.0 : 0.0);
    gauge("cotrain_actor_envs", "Environment copies E.").Set(o_.envs);
    counter("cotrain_actor_fragments_sent_total",
            "Fragments sent to the learner (handed to the stream).", totals_.fragments_sent);
    counter("cotrain_actor_env_steps_sent_total",
            "Env steps sent to the learner (handed to the stream).", totals_.steps_sent);
    counter("cotrain_actor_weight_updates_total", "Weight versions applied.",
            totals_.weight_updates);
    counter("cotrain_actor_sessions_total", "Sessions opened with a learner.", totals_.sessions);
    auto& sample = prometheus::BuildHistogram()
                       .Name("cotrain_actor_sample_seconds")
                       .Help(
                           "Wall time of sampling one fragment (L steps of E env copies), "
                           "seconds.")
                       .Register(r)
                       .Add({}, DurationBucketsSeconds());
    if (sample_seconds >= 0) sample.Observe(sample_seconds);
  }

  // --- the learner's config ---

  // Checks the reply against this build and (re)creates the sampler when the config changed.
  Status Prepare(const v1::HelloReply& reply) {
    if (reply.protocol_version() != wire::kProtocolVersion) {
      return FailedPrecondition("learner speaks protocol " +
                                std::to_string(reply.protocol_version()));
    }
    Result<Config> cfg = LoadConfigFromString(reply.config_yaml(), "<learner config>");
    if (!cfg.ok()) return cfg.status();
    if (!ShapesMatch(reply.shapes(), *cfg)) {
      return FailedPrecondition("the learner's shapes do not match this actor's build");
    }
    if (const Status st = EnsureSampler(*cfg, reply.config_yaml()); !st.ok()) return st;
    spdlog::info("actor {}: registered as {} at {} in run {} ({} envs x {} steps per fragment{})",
                 o_.name, reply.actor_id(), connection_.address(), reply.run_id(), o_.envs,
                 reply.shapes().fragment_length(), reply.sync() ? ", sync" : "");
    return OkStatus();
  }

  bool ShapesMatch(const v1::Shapes& s, const Config& cfg) const {
    return s.num_envs() == o_.envs && s.fragment_length() == cfg.train.fragment_length &&
           s.obs_dim_size() == kNumAgents && s.obs_dim(0) == ObsDim(AgentId::kObserver) &&
           s.obs_dim(1) == ObsDim(AgentId::kTarget);
  }

  // Keeps the sampler (its environments carry on) unless `yaml` differs from the one it was
  // made with.
  Status EnsureSampler(const Config& cfg, const std::string& yaml) {
    if (sampler_ && yaml == config_yaml_) return OkStatus();
    sampler_ = std::make_unique<Sampler>(cfg, o_.envs, o_.seed);
    if (!sampler_->init_status().ok()) {  // a frozen agent's policy file it cannot load
      const Status st = sampler_->init_status();
      sampler_.reset();
      return st;
    }
    config_yaml_ = yaml;
    return OkStatus();
  }

  // --- the session ---

  // One Session stream: samples and sends fragments until it ends, then closes it.
  SessionEnd Session(const v1::HelloReply& reply) {
    if (stats_) stats_->sessions++;
    totals_.sessions++;
    PublishMetrics(/*connected=*/true);
    have_weights_ = false;
    version_of_count_ = -1;
    sent_this_version_ = 0;
    SessionStream::Metadata metadata = connection_.CallMetadata();
    metadata.emplace_back(wire::kActorIdMetadataKey, reply.actor_id());
    SessionStream stream(connection_.stub(), metadata, reply.max_unacked_fragments(), o_.stop);
    const SessionEnd end = Stream(reply, &stream);
    const grpc::Status status = stream.Close(/*cancel=*/end == SessionEnd::kLocalStop);
    CountWritten(stream.written());
    PublishMetrics(/*connected=*/false);
    return end == SessionEnd::kBroken ? Diagnose(status) : end;
  }

  // The sampling loop: weights are applied between fragments, and a fragment is sampled only
  // when flow control admits it. Returns kBroken when the stream ended without Stop or the
  // weights could not be applied.
  SessionEnd Stream(const v1::HelloReply& reply, SessionStream* stream) {
    while (true) {
      switch (stream->Await(MaySample(reply), &weights_)) {
        case Turn::kStop:
          spdlog::info("actor {}: learner says stop ({})", o_.name, stream->stop_reason());
          return SessionEnd::kStop;
        case Turn::kLocalStop:
          return SessionEnd::kLocalStop;
        case Turn::kEnded:
          return SessionEnd::kBroken;
        case Turn::kApplyWeights:
          if (!ApplyWeights()) return SessionEnd::kBroken;
          break;
        case Turn::kSample:
          SendFragment(reply.actor_id(), stream);
          break;
      }
    }
  }

  // Whether the next fragment may be sampled: there are weights, and in sync mode this actor has
  // not yet sent its share (fragments_per_version) for the current version.
  bool MaySample(const v1::HelloReply& reply) const {
    const int share = reply.fragments_per_version();
    return have_weights_ && (share <= 0 || sent_this_version_ < share);
  }

  bool ApplyWeights() {
    const Status st = sampler_->SetWeights(wire::FromProto(weights_));
    if (!st.ok()) {
      spdlog::error("actor {}: cannot apply weights version {}: {}", o_.name, weights_.version(),
                    st.message());
      return false;
    }
    have_weights_ = true;
    if (stats_) stats_->weight_updates++;
    totals_.weight_updates++;
    PublishMetrics(/*connected=*/true);
    if (sampler_->policy_version() != version_of_count_) {
      version_of_count_ = sampler_->policy_version();
      sent_this_version_ = 0;
    }
    return true;
  }

  void SendFragment(const std::string& actor_id, SessionStream* stream) {
    const auto t0 = Clock::now();
    sampler_->Sample(&fragment_);
    const double sample_s = std::chrono::duration<double>(Clock::now() - t0).count();
    wire::ToProto(fragment_, actor_id, stream->next_sequence(), &message_);
    message_.set_sample_seconds(sample_s);
    stream->Write(&message_, fragment_.env_steps());
    sent_this_version_++;
    // Written, not yet acknowledged: the totals count what left this actor.
    totals_.fragments_sent++;
    totals_.steps_sent += fragment_.env_steps();
    PublishMetrics(/*connected=*/true, sample_s);
  }

  void CountWritten(const SessionStream::Written& written) {
    if (!stats_) return;
    stats_->fragments_sent += written.fragments;
    stats_->steps_sent += written.env_steps;
  }

  // Why a session ended without Stop, from the call's final status (logged): a refusal by the
  // learner ends the actor, anything else is retried with a new Hello.
  SessionEnd Diagnose(const grpc::Status& st) const {
    if (Stopped(o_)) return SessionEnd::kLocalStop;
    if (st.error_code() == grpc::StatusCode::UNAUTHENTICATED) {
      spdlog::error("actor {}: the learner refused our token: {} (exit {})", o_.name,
                    st.error_message(), kExitUnauthenticated);
      return SessionEnd::kUnauthenticated;
    }
    if (IsRefusal(st)) {
      spdlog::error("actor {}: the learner refused a fragment: {} (exit {})", o_.name,
                    st.error_message(), kExitRefused);
      return SessionEnd::kRefused;
    }
    spdlog::warn("actor {}: session ended ({}: {}); reconnecting", o_.name,
                 static_cast<int>(st.error_code()), st.error_message());
    return SessionEnd::kBroken;
  }

  const ActorOptions o_;  // with its name set
  ActorStats* stats_;
  LearnerConnection connection_;  // uses o_
  ActorStats totals_;  // for o_.metrics: fragments and steps as written, not as delivered
  std::unique_ptr<Sampler> sampler_;
  std::string config_yaml_;  // the config sampler_ was made with
  // Buffers reused from fragment to fragment.
  v1::WeightsUpdate weights_;
  Fragment fragment_;
  v1::RolloutFragment message_;
  // Per session:
  bool have_weights_ = false;
  int64_t version_of_count_ = -1;  // version the count below refers to
  int sent_this_version_ = 0;      // fragments sent with that version
};

}  // namespace

uint64_t DistinctSeed() {
  char host[256] = {0};
  gethostname(host, sizeof(host) - 1);
  // splitmix64 of the mixed parts: nearby pids and times give unrelated seeds.
  uint64_t x = static_cast<uint64_t>(getpid()) * 0x9E3779B97F4A7C15ull ^
               static_cast<uint64_t>(std::chrono::system_clock::now().time_since_epoch().count()) ^
               std::hash<std::string>{}(host);
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return (x ^ (x >> 31)) >> 1;  // below 2^63: it prints and parses back as --seed
}

std::string DefaultActorName() {
  char host[256] = {0};
  gethostname(host, sizeof(host) - 1);
  return std::string(host) + ":" + std::to_string(getpid());
}

std::vector<std::string> LearnerOrder(const std::vector<std::string>& addresses, int start,
                                      const std::string& name) {
  if (addresses.empty()) return {};
  size_t first = 0;
  if (start >= 0) {
    first = static_cast<size_t>(start) % addresses.size();
  } else {
    uint64_t h = 14695981039346656037ull;  // FNV-1a, 64 bit: stable across builds and hosts
    for (const unsigned char c : name) h = (h ^ c) * 1099511628211ull;
    first = h % addresses.size();
  }
  std::vector<std::string> order;
  for (size_t i = 0; i < addresses.size(); ++i) {
    order.push_back(addresses[(first + i) % addresses.size()]);
  }
  return order;
}

int RunActor(const ActorOptions& options, ActorStats* stats) {
  Actor actor(options, stats);
  return actor.Run();
}

}  // namespace cotrain::actor
