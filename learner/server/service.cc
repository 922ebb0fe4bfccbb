#include "learner/server/service.h"

#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <optional>
#include <string_view>

#include "proto/wire/convert.h"
#include "proto/wire/protocol.h"
#include "proto/wire/security.h"

namespace cotrain::server {

using cotrain::v1::LearnerMessage;
using cotrain::v1::RolloutFragment;

// One per actor stream. Its flags are guarded by the hub's lock, except in_ (owned by the single
// outstanding read) and pending_ (written by the read reaction before it takes the lock, then only
// under it).
class SessionReactor final : public grpc::ServerBidiReactor<RolloutFragment, LearnerMessage>,
                             public SessionPeer {
 public:
  SessionReactor(SessionHub* hub, grpc::CallbackServerContext* ctx, size_t max_message_bytes)
      : hub_(hub), ctx_(ctx), max_message_bytes_(max_message_bytes) {
    // The actor id from the call metadata (Session calls carry it), so that a session that gets
    // Stop before its first fragment is still known to belong to its actor. Fragments must carry
    // the same id (checked in OnReadDone).
    const auto& md = ctx_->client_metadata();
    const auto it = md.find(wire::kActorIdMetadataKey);
    if (it != md.end()) actor_id_.assign(it->second.data(), it->second.size());
    const auto l = hub_->Lock();
    hub_->OpenLocked(this);
    StartRead(&in_);
    WriteNextLocked();
  }

  void OnReadDone(bool ok) override {
    if (!ok) {  // the actor half-closed its side, or the stream broke
      const auto l = hub_->Lock();
      FinishLocked(grpc::Status::OK);
      return;
    }
    ExpectedShapes shapes;
    bool known = false;
    bool stopping = false;
    {
      const auto l = hub_->Lock();
      known = hub_->ActorShapesLocked(in_.actor_id(), &shapes);
      stopping = hub_->StoppingLocked();
      if (actor_id_.empty()) actor_id_ = in_.actor_id();
    }
    Status st;
    if (in_.actor_id() != actor_id_) {
      st = FailedPrecondition("fragment " + std::to_string(in_.sequence()) + " carries actor id '" +
                              in_.actor_id() + "' but this session belongs to '" + actor_id_ + "'");
    } else {
      st = ValidateFragment(in_, known ? &shapes : nullptr, hub_->current_version(),
                            max_message_bytes_);
    }
    if (!st.ok()) {
      spdlog::warn("refused from {}: {}", ctx_->peer(), st.message());
      hub_->CountRefusal(st);
      const auto l = hub_->Lock();
      FinishLocked(ToGrpc(st));
      return;
    }
    if (in_.sequence() > next_sequence_) hub_->CountSequenceGap(in_.sequence() - next_sequence_);
    next_sequence_ = in_.sequence() + 1;
    if (stopping) {  // keep draining until the actor closes; nothing is queued any more
      const auto l = hub_->Lock();
      DrainLocked();
      return;
    }
    pending_.fragment = wire::FromProto(in_);
    pending_.actor_id = in_.actor_id();
    pending_.sequence = in_.sequence();
    const auto l = hub_->Lock();
    RetryPushLocked();
  }

  void OnWriteDone(bool ok) override {
    const auto l = hub_->Lock();
    if (ok && out_ && out_->has_stop()) stop_delivered_ = true;
    writing_ = false;
    out_.reset();
    if (ok) WriteNextLocked();
  }

  void OnCancel() override {
    const auto l = hub_->Lock();
    FinishLocked(grpc::Status::CANCELLED);
  }

  void OnDone() override {
    hub_->Close(this, ctx_->IsCancelled());
    delete this;
  }

  // --- SessionPeer: called with the hub's lock held ---
  void RetryPushLocked() override {
    if (finished_) return;
    switch (hub_->PushLocked(this, &pending_, parked_)) {
      case SessionHub::PushOutcome::kQueued:
        parked_ = false;
        StartRead(&in_);
        break;
      case SessionHub::PushOutcome::kParked:
        parked_ = true;
        break;
      case SessionHub::PushOutcome::kStopping:
        DrainLocked();
        break;
    }
  }

  void WriteNextLocked() override {
    if (finished_ || writing_ || stop_sent_) return;
    bool is_stop = false;
    std::shared_ptr<const LearnerMessage> next = hub_->NextMessageLocked(sent_version_, &is_stop);
    if (is_stop) {
      stop_sent_ = true;
    } else if (next) {
      sent_version_ = next->weights().version();
    } else if (acked_ > sent_ack_) {
      auto ack = std::make_shared<LearnerMessage>();
      ack->mutable_ack()->set_sequence(static_cast<uint64_t>(acked_));
      sent_ack_ = acked_;
      next = std::move(ack);
    } else {
      return;
    }
    out_ = std::move(next);
    writing_ = true;
    StartWrite(out_.get());
  }

  void FinishLocked(const grpc::Status& st) override {
    if (finished_) return;
    finished_ = true;
    Finish(st);
  }

  // After Stop: the pending fragment is discarded and the stream is drained until the actor closes.
  void DrainLocked() override {
    parked_ = false;
    if (finished_) return;
    hub_->CountAfterStop();
    StartRead(&in_);
  }

  void AckLocked(uint64_t sequence) override {
    if (static_cast<int64_t>(sequence) > acked_) acked_ = static_cast<int64_t>(sequence);
    WriteNextLocked();
  }
  const std::string& actor_id() const override { return actor_id_; }
  bool stop_delivered() const override { return stop_delivered_; }

 private:
  SessionHub* const hub_;
  grpc::CallbackServerContext* const ctx_;
  const size_t max_message_bytes_;
  RolloutFragment in_;
  QueuedFragment pending_;
  std::string actor_id_;
  uint64_t next_sequence_ = 0;
  std::shared_ptr<const LearnerMessage> out_;  // the message being written
  int64_t sent_version_ = -1;
  int64_t acked_ = -1;     // highest sequence the trainer is done with
  int64_t sent_ack_ = -1;  // highest sequence acknowledged to the actor
  bool parked_ = false;    // waiting in the hub for queue space
  bool writing_ = false;
  bool stop_sent_ = false;
  bool stop_delivered_ = false;  // the Stop message was written to the transport
  bool finished_ = false;
};

// A Session refused before anything is read (missing or wrong token).
class RefusedSession final : public grpc::ServerBidiReactor<RolloutFragment, LearnerMessage> {
 public:
  explicit RefusedSession(const grpc::Status& status) { Finish(status); }
  void OnDone() override { delete this; }
};

LearnerService::LearnerService(ServiceOptions options)
    : options_(std::move(options)),
      config_yaml_(DumpConfig(options_.config)),
      max_message_bytes_(static_cast<size_t>(options_.config.service.max_message_mb) << 20),
      hub_(options_.queue_capacity) {}

LearnerService::~LearnerService() = default;

void LearnerService::PublishWeights(const PolicyWeights& w) {
  auto msg = std::make_shared<LearnerMessage>();
  wire::ToProto(w, msg->mutable_weights());
  hub_.PublishWeights(std::move(msg), w.version);
}

void LearnerService::Ack(const std::string& actor_id, uint64_t sequence) {
  hub_.Ack(actor_id, sequence);
}

void LearnerService::BeginStop(const std::string& reason) {
  auto msg = std::make_shared<LearnerMessage>();
  msg->mutable_stop()->set_reason(reason);
  hub_.BeginStop(std::move(msg));
}

void LearnerService::CancelAllSessions() {
  hub_.CancelAllSessions(grpc::Status(grpc::StatusCode::UNAVAILABLE, "learner shutting down"));
}

size_t LearnerService::NumSessions() const { return hub_.NumSessions(); }

size_t LearnerService::NumRegisteredActors() const { return hub_.NumRegisteredActors(); }

bool LearnerService::AllActorsStopped() const { return hub_.AllActorsStopped(); }

grpc::Status LearnerService::CheckToken(grpc::CallbackServerContext* ctx, const char* rpc) {
  if (options_.token.empty()) return grpc::Status::OK;
  const auto& md = ctx->client_metadata();
  const auto it = md.find(wire::kAuthMetadataKey);
  std::optional<std::string_view> authorization;
  if (it != md.end()) authorization.emplace(it->second.data(), it->second.size());
  const wire::TokenCheck check = wire::CheckBearerToken(authorization, options_.token);
  if (check == wire::TokenCheck::kAccepted) return grpc::Status::OK;
  hub_.counters().calls_unauthenticated++;
  int64_t suppressed = 0;
  if (auth_log_limiter_.Allow(LogLimiter::Clock::now(), &suppressed)) {
    spdlog::warn("refused {} from {}: {} (UNAUTHENTICATED){}", rpc, ctx->peer(),
                 check == wire::TokenCheck::kWrong ? "wrong token" : "no token",
                 suppressed > 0
                     ? " [" + std::to_string(suppressed) + " more refused calls were not logged]"
                     : std::string());
  }
  return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, wire::TokenRefusalMessage(check));
}

grpc::ServerUnaryReactor* LearnerService::Hello(grpc::CallbackServerContext* ctx,
                                                const cotrain::v1::HelloRequest* req,
                                                cotrain::v1::HelloReply* reply) {
  grpc::ServerUnaryReactor* reactor = ctx->DefaultReactor();
  if (grpc::Status auth = CheckToken(ctx, "Hello"); !auth.ok()) {
    reactor->Finish(auth);
    return reactor;
  }
  const Status st = ValidateHello(*req, options_.config, max_message_bytes_);
  if (!st.ok()) {
    spdlog::warn("refused Hello from {} ({}): {}", ctx->peer(), req->actor_name(), st.message());
    hub_.CountHelloRefusal(st);
    reactor->Finish(ToGrpc(st));
    return reactor;
  }
  ActorInfo info;
  info.name = req->actor_name();
  info.shapes = ShapesFor(options_.config, req->num_envs());
  info.seed = req->seed();
  std::string stop_reason;
  const std::optional<std::string> registered = hub_.RegisterActor(std::move(info), &stop_reason);
  if (!registered) {  // the run is over: not registered, told to exit (HelloReply.finished_reason)
    hub_.counters().hellos_after_stop++;
    spdlog::info("hello from {} ({}) after the run finished: told to stop", ctx->peer(),
                 req->actor_name());
    reply->set_run_id(options_.run_id);
    reply->set_protocol_version(kProtocolVersion);
    reply->set_finished_reason(stop_reason.empty() ? "run finished" : stop_reason);
    reactor->Finish(grpc::Status::OK);
    return reactor;
  }
  const std::string& id = *registered;
  hub_.counters().hellos++;
  spdlog::info("hello from {} ({}, {} envs, seed {}, build {}): registered as {}", ctx->peer(),
               req->actor_name(), req->num_envs(), req->seed(), req->build(), id);
  reply->set_actor_id(id);
  reply->set_run_id(options_.run_id);
  reply->set_protocol_version(kProtocolVersion);
  reply->set_config_yaml(config_yaml_);
  const ExpectedShapes s = ShapesFor(options_.config, req->num_envs());
  cotrain::v1::Shapes* sh = reply->mutable_shapes();
  sh->set_num_envs(s.num_envs);
  sh->set_fragment_length(s.fragment_length);
  sh->add_obs_dim(s.obs_dim[0]);
  sh->add_obs_dim(s.obs_dim[1]);
  sh->set_action_dim(1);
  reply->set_policy_version(hub_.current_version());
  reply->set_sync(options_.config.service.sync);
  reply->set_max_message_mb(options_.config.service.max_message_mb);
  reply->set_max_unacked_fragments(options_.config.service.max_unacked_fragments);
  if (options_.config.service.sync) {
    // Enough for this actor alone to fill a train batch.
    const int64_t per_fragment = static_cast<int64_t>(s.num_envs) * s.fragment_length;
    reply->set_fragments_per_version(static_cast<int32_t>(
        (options_.config.ppo.train_batch_size + per_fragment - 1) / per_fragment));
  }
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

grpc::ServerBidiReactor<RolloutFragment, LearnerMessage>* LearnerService::Session(
    grpc::CallbackServerContext* ctx) {
  if (grpc::Status auth = CheckToken(ctx, "Session"); !auth.ok()) return new RefusedSession(auth);
  return new SessionReactor(&hub_, ctx, max_message_bytes_);
}

std::unique_ptr<grpc::Server> StartServer(LearnerService* service, const std::string& listen,
                                          int max_message_mb, int* bound_port,
                                          const wire::ServerSecurity* security) {
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder b;
  b.AddListeningPort(listen, wire::ServerCredentialsFor(security), bound_port);
  b.RegisterService(service);
  const int bytes = max_message_mb * (1 << 20);
  b.SetMaxReceiveMessageSize(bytes);
  b.SetMaxSendMessageSize(bytes);
  // Keepalive (proto/wire/protocol.h): ping idle streams, drop a peer that does not answer, let
  // actors ping as often as they do without being refused.
  b.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, wire::kLearnerPingMs);
  b.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, wire::kPingTimeoutMs);
  b.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  b.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS,
                       wire::kMinPingIntervalMs);
  b.AddChannelArgument(GRPC_ARG_HTTP2_MAX_PING_STRIKES, 0);
  std::unique_ptr<grpc::Server> server = b.BuildAndStart();
  if (server) {
    server->GetHealthCheckService()->SetServingStatus("cotrain.v1.Learner", true);
  }
  return server;
}

}  // namespace cotrain::server

namespace cotrain::server {

std::unique_ptr<grpc::Server> StartHealthServer(const std::string& addr, int* bound_port) {
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder b;
  b.AddListeningPort(addr, wire::ServerCredentialsFor(nullptr), bound_port);  // plaintext
  b.SetMaxReceiveMessageSize(64 << 10);  // health requests are a service name
  // The base Learner service answers every method with UNIMPLEMENTED; registering it makes this a
  // callback server (gRPC refuses a server without services and without a polled completion
  // queue). One small object per health server, alive as long as the process (a server must not
  // outlive its services).
  b.RegisterService(new cotrain::v1::Learner::CallbackService());
  std::unique_ptr<grpc::Server> server = b.BuildAndStart();
  if (server && server->GetHealthCheckService() != nullptr) {
    server->GetHealthCheckService()->SetServingStatus("cotrain.v1.Learner", true);
  }
  return server;
}

}  // namespace cotrain::server
