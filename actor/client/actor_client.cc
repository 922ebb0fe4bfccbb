#include "actor/client/actor_client.h"

#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <thread>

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

// First retry delay after a failed Hello, and the pause before Hello after a broken session, s.
constexpr double kInitialBackoffS = 0.1;
// An unreachable learner is logged on the first failed Hello and then on every this many.
constexpr int kUnreachableLogEvery = 10;

bool Stopped(const ActorOptions& o) { return o.stop != nullptr && o.stop->load(); }

// Sleeps up to `seconds`, waking early (within 20 ms) when stopped.
void Nap(const ActorOptions& o, double seconds) {
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  while (!Stopped(o) && Clock::now() < end) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

std::shared_ptr<grpc::Channel> MakeChannel(const ActorOptions& o, const std::string& target) {
  grpc::ChannelArguments args;
  const int bytes = o.max_message_mb * (1 << 20);
  args.SetMaxReceiveMessageSize(bytes);
  args.SetMaxSendMessageSize(bytes);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 5000);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 5000);
  args.SetInt(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  args.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, static_cast<int>(o.max_backoff_s * 1000));
  std::shared_ptr<grpc::ChannelCredentials> creds =
      wire::ChannelCredentialsFor(o.tls_ca_pem, o.tls_server_name, &args);
  return grpc::CreateCustomChannel(target, creds, args);
}

// "host:port" -> "host", "[v6]:port" -> "v6" (the name TLS checks by default).
std::string HostOf(const std::string& target) {
  std::string t = target;
  const size_t scheme = t.find("://");
  if (scheme != std::string::npos) t = t.substr(scheme + 3);
  if (!t.empty() && t[0] == '[') {
    const size_t close = t.find(']');
    return close == std::string::npos ? t : t.substr(1, close - 1);
  }
  const size_t colon = t.rfind(':');
  return colon == std::string::npos ? t : t.substr(0, colon);
}

// The metadata every call carries: the token, if any.
SessionStream::Metadata CallMetadata(const ActorOptions& o) {
  if (o.token.empty()) return {};
  return {wire::BearerMetadata(o.token)};
}

// A failed TLS handshake because the learner's certificate does not verify against our CA or does
// not carry the expected name: retrying cannot help. (gRPC reports it as UNAVAILABLE with the TLS
// library's reason in the message.)
bool IsCertificateFailure(const grpc::Status& st) {
  const std::string& m = st.error_message();
  for (const char* needle : {"CERTIFICATE_VERIFY_FAILED", "certificate verify failed", "Peer name",
                             "not in peer certificate", "Hostname Verification"}) {
    if (m.find(needle) != std::string::npos) return true;
  }
  return false;
}

// A refusal of the message itself (learner.proto): the same actor would be refused again.
bool IsRefusal(const grpc::Status& st) {
  return st.error_code() == grpc::StatusCode::INVALID_ARGUMENT ||
         st.error_code() == grpc::StatusCode::FAILED_PRECONDITION;
}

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
  Actor(const ActorOptions& o, ActorStats* stats) : o_(o), stats_(stats) {
    if (o_.name.empty()) o_.name = DefaultActorName();
    addresses_.push_back(o_.learner);
    addresses_.insert(addresses_.end(), o_.other_learners.begin(), o_.other_learners.end());
  }

  // Hello, then one session, again after every broken session; returns the process exit code.
  int Run() {
    UseAddress(0);
    while (true) {
      v1::HelloReply reply;
      if (const std::optional<int> code = Connect(&reply)) return *code;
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
      if (current_ != 0) UseAddress(0);  // home first again: a restarted group wants its actors
      Nap(o_, kInitialBackoffS);
    }
  }

 private:
  const std::string& Address() const { return addresses_[current_]; }

  void UseAddress(size_t index) {
    if (o_.metrics != nullptr) {
      auto& in_use = prometheus::BuildGauge()
                         .Name("cotrain_actor_learner_in_use")
                         .Help("1 for the learner address this actor feeds now, 0 for the others.")
                         .Register(*o_.metrics);
      for (size_t i = 0; i < addresses_.size(); ++i) {
        in_use.Add({{"address", addresses_[i]}}).Set(i == index ? 1.0 : 0.0);
      }
    }
    current_ = index;
    stub_ = v1::Learner::NewStub(MakeChannel(o_, Address()));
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

  // After failover_s without an answer from the current address, the next one (round robin).
  void MaybeFailOver(Clock::time_point* unreachable_since) {
    if (addresses_.size() < 2) return;
    const double s = std::chrono::duration<double>(Clock::now() - *unreachable_since).count();
    if (s < o_.failover_s) return;
    const std::string from = Address();
    UseAddress((current_ + 1) % addresses_.size());
    spdlog::warn("actor {}: learner {} unreachable for {:.1f} s; moving to {}", o_.name, from, s,
                 Address());
    *unreachable_since = Clock::now();
  }

  // --- Hello ---

  // Calls Hello until the learner answers, waiting 0.1 s, 0.2 s, ... up to max_backoff_s between
  // attempts. Returns an exit code instead when the actor is to end: stopped, gave up after
  // give_up_s, or a failure that retrying cannot fix.
  std::optional<int> Connect(v1::HelloReply* reply) {
    const auto since = Clock::now();
    auto this_address_since = since;
    double backoff = kInitialBackoffS;
    for (int failures = 0; !Stopped(o_); ++failures) {
      reply->Clear();
      // With --give-up-after, no call and no nap outlasts it: an unreachable learner ends the
      // actor when it said, not at the end of a 5 s Hello deadline.
      call_cap_s_ = RemainingS(since);
      const grpc::Status st = HelloWithReason(reply);
      if (st.ok()) return std::nullopt;
      if (const std::optional<int> code = FinalHelloFailure(st)) return code;
      if (failures % kUnreachableLogEvery == 0) {
        spdlog::info("actor {}: learner {} not reachable ({}); retrying", o_.name, Address(),
                     st.error_message());
      }
      if (GaveUp(since)) return kExitGaveUp;
      MaybeFailOver(&this_address_since);
      Nap(o_, std::min(backoff, RemainingS(since)));
      backoff = std::min(2 * backoff, o_.max_backoff_s);
    }
    return kExitOk;
  }

  // Seconds left of give_up_s since `since` (a little more, so that the check after it fires),
  // or infinity without --give-up-after.
  double RemainingS(Clock::time_point since) const {
    if (o_.give_up_s <= 0) return std::numeric_limits<double>::infinity();
    const double used = std::chrono::duration<double>(Clock::now() - since).count();
    return std::max(o_.give_up_s - used, 0.0) + 0.02;
  }

  // Hello; with TLS, a Hello that only timed out waiting for the channel is repeated failing
  // fast, since only such a call carries the connection's last error (e.g. the TLS handshake's).
  grpc::Status HelloWithReason(v1::HelloReply* reply) {
    const grpc::Status st = Hello(reply, /*wait_for_ready=*/true);
    if (st.ok() || o_.tls_ca_pem.empty() ||
        (st.error_code() != grpc::StatusCode::DEADLINE_EXCEEDED &&
         st.error_code() != grpc::StatusCode::UNAVAILABLE)) {
      return st;
    }
    reply->Clear();
    return Hello(reply, /*wait_for_ready=*/false);
  }

  grpc::Status Hello(v1::HelloReply* reply, bool wait_for_ready) {
    grpc::ClientContext ctx;
    ctx.set_deadline(
        std::chrono::system_clock::now() +
        std::chrono::duration_cast<std::chrono::system_clock::duration>(
            std::chrono::duration<double>(std::min(o_.hello_deadline_s, call_cap_s_))));
    ctx.set_wait_for_ready(wait_for_ready);
    for (const auto& [key, value] : CallMetadata(o_)) ctx.AddMetadata(key, value);
    v1::HelloRequest req;
    req.set_protocol_version(wire::kProtocolVersion);
    req.set_actor_name(o_.name);
    req.set_num_envs(o_.envs);
    req.set_seed(o_.seed);
    req.set_build(std::string("cotrain-actor ") + __DATE__ + " " + __TIME__);
    return stub_->Hello(&ctx, req, reply);
  }

  // The exit code for a failed Hello that retrying cannot fix (logged), else nullopt.
  std::optional<int> FinalHelloFailure(const grpc::Status& st) const {
    if (st.error_code() == grpc::StatusCode::UNAUTHENTICATED) {
      spdlog::error("actor {}: the learner refused our token: {} (exit {})", o_.name,
                    st.error_message(), kExitUnauthenticated);
      return kExitUnauthenticated;
    }
    if (!o_.tls_ca_pem.empty() && IsCertificateFailure(st)) {
      spdlog::error(
          "actor {}: the learner {} is not trusted: its TLS certificate does not verify "
          "against --tls-ca or does not name '{}' (--tls-server-name): {} (exit {})",
          o_.name, Address(), o_.tls_server_name.empty() ? HostOf(Address()) : o_.tls_server_name,
          st.error_message(), kExitTlsFailed);
      return kExitTlsFailed;
    }
    if (IsRefusal(st)) {
      spdlog::error("actor {}: the learner refused Hello: {}", o_.name, st.error_message());
      return kExitRefused;
    }
    return std::nullopt;
  }

  bool GaveUp(Clock::time_point unconnected_since) const {
    if (o_.give_up_s <= 0) return false;
    const double s = std::chrono::duration<double>(Clock::now() - unconnected_since).count();
    if (s <= o_.give_up_s) return false;
    spdlog::error("actor {}: no learner at {} for {:.1f} s (--give-up-after); exit {}", o_.name,
                  addresses_.size() == 1
                      ? Address()
                      : "any of the " + std::to_string(addresses_.size()) + " addresses",
                  s, kExitGaveUp);
    return true;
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
                 o_.name, reply.actor_id(), Address(), reply.run_id(), o_.envs,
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
    SessionStream::Metadata metadata = CallMetadata(o_);
    metadata.emplace_back(wire::kActorIdMetadataKey, reply.actor_id());
    SessionStream stream(stub_.get(), metadata, reply.max_unacked_fragments(), o_.stop);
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

  ActorOptions o_;
  ActorStats* stats_;
  std::vector<std::string> addresses_;  // home first, then o_.other_learners
  size_t current_ = 0;                  // index into addresses_ of the stub's learner
  std::unique_ptr<v1::Learner::Stub> stub_;
  ActorStats totals_;  // for o_.metrics: fragments and steps as written, not as delivered
  // The longest the next Hello may take, s (what is left of give_up_s; infinity without it).
  double call_cap_s_ = std::numeric_limits<double>::infinity();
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
