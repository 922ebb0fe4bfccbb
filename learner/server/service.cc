#include "learner/server/service.h"

#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <string_view>

#include "proto/wire/convert.h"
#include "proto/wire/security.h"

namespace cotrain::server {

using cotrain::v1::LearnerMessage;
using cotrain::v1::RolloutFragment;

// One per actor stream. Every member below is guarded by service->mu_, except in_ (owned by the
// single outstanding read) and pending_ (written by the read reaction before it takes mu_, then
// only under mu_).
class SessionReactor final : public grpc::ServerBidiReactor<RolloutFragment, LearnerMessage> {
 public:
  SessionReactor(LearnerService* s, grpc::CallbackServerContext* ctx) : s_(s), ctx_(ctx) {
    // The actor id from the call metadata (newer actors send it), so that a session that gets
    // Stop before its first fragment is still known to belong to its actor. Fragments must carry
    // the same id (checked in OnReadDone).
    const auto& md = ctx_->client_metadata();
    const auto it = md.find(wire::kActorIdMetadataKey);
    if (it != md.end()) actor_id_.assign(it->second.data(), it->second.size());
    std::lock_guard<std::recursive_mutex> l(s_->mu_);
    s_->sessions_.insert(this);
    s_->counters_.sessions_opened++;
    StartRead(&in_);
    MaybeWriteLocked();
  }

  void OnReadDone(bool ok) override {
    if (!ok) {  // the actor half-closed its side, or the stream broke
      std::lock_guard<std::recursive_mutex> l(s_->mu_);
      FinishLocked(grpc::Status::OK);
      return;
    }
    ExpectedShapes shapes;
    bool known = false;
    bool stopping = false;
    {
      std::lock_guard<std::recursive_mutex> l(s_->mu_);
      auto it = s_->actors_.find(in_.actor_id());
      if (it != s_->actors_.end()) {
        known = true;
        shapes = it->second.shapes;
      }
      stopping = s_->stop_msg_ != nullptr;
      if (actor_id_.empty()) actor_id_ = in_.actor_id();
    }
    Status st;
    if (in_.actor_id() != actor_id_) {
      st = FailedPrecondition("fragment " + std::to_string(in_.sequence()) + " carries actor id '" +
                              in_.actor_id() + "' but this session belongs to '" + actor_id_ + "'");
    } else {
      st = ValidateFragment(in_, known ? &shapes : nullptr, s_->current_version(),
                            s_->max_message_bytes_);
    }
    if (!st.ok()) {
      spdlog::warn("refused from {}: {}", ctx_->peer(), st.message());
      s_->CountRefusal(st);
      std::lock_guard<std::recursive_mutex> l(s_->mu_);
      FinishLocked(ToGrpc(st));
      return;
    }
    if (in_.sequence() > next_sequence_)
      s_->counters_.sequence_gaps += in_.sequence() - next_sequence_;
    next_sequence_ = in_.sequence() + 1;
    if (stopping) {  // keep draining until the actor closes; nothing is queued any more
      std::lock_guard<std::recursive_mutex> l(s_->mu_);
      DrainLocked();
      return;
    }
    pending_.fragment = wire::FromProto(in_);
    pending_.actor_id = in_.actor_id();
    pending_.sequence = in_.sequence();
    std::lock_guard<std::recursive_mutex> l(s_->mu_);
    TryPushLocked();
  }

  void OnWriteDone(bool ok) override {
    std::lock_guard<std::recursive_mutex> l(s_->mu_);
    if (ok && out_ && out_->has_stop()) stop_delivered_ = true;
    writing_ = false;
    out_.reset();
    if (ok) MaybeWriteLocked();
  }

  void OnCancel() override {
    std::lock_guard<std::recursive_mutex> l(s_->mu_);
    FinishLocked(grpc::Status::CANCELLED);
  }

  void OnDone() override {
    s_->Unregister(this, ctx_->IsCancelled());
    delete this;
  }

  // --- called by the service under mu_ ---
  void TryPushLocked() {
    if (finished_) return;
    if (s_->stop_msg_) {  // stopping: the queue is closed
      DrainLocked();
      return;
    }
    const int64_t steps = pending_.fragment.env_steps();
    if (s_->queue_.TryPush(pending_)) {
      parked_ = false;
      s_->counters_.fragments_received++;
      s_->counters_.steps_received += steps;
      StartRead(&in_);
    } else if (!parked_) {
      parked_ = true;
      s_->parked_.push_back(this);
      s_->counters_.backpressure_waits++;
    } else {
      s_->parked_.push_back(this);
    }
  }

  void MaybeWriteLocked() {
    if (finished_ || writing_ || stop_sent_) return;
    if (s_->stop_msg_) {
      out_ = s_->stop_msg_;
      stop_sent_ = true;
    } else if (s_->weights_msg_ && s_->weights_msg_->weights().version() > sent_version_) {
      out_ = s_->weights_msg_;
      sent_version_ = out_->weights().version();
    } else if (acked_ > sent_ack_) {
      auto ack = std::make_shared<LearnerMessage>();
      ack->mutable_ack()->set_sequence(static_cast<uint64_t>(acked_));
      sent_ack_ = acked_;
      out_ = std::move(ack);
    } else {
      return;
    }
    writing_ = true;
    StartWrite(out_.get());
  }

  void FinishLocked(const grpc::Status& st) {
    if (finished_) return;
    finished_ = true;
    Finish(st);
  }

  // After Stop: the pending fragment is discarded and the stream is drained until the actor closes.
  void DrainLocked() {
    parked_ = false;
    if (finished_) return;
    s_->counters_.fragments_after_stop++;
    StartRead(&in_);
  }

  void AckLocked(uint64_t sequence) {
    if (static_cast<int64_t>(sequence) > acked_) acked_ = static_cast<int64_t>(sequence);
    MaybeWriteLocked();
  }
  const std::string& actor_id() const { return actor_id_; }
  bool stop_delivered() const { return stop_delivered_; }

  bool parked_ = false;

 private:
  LearnerService* const s_;
  grpc::CallbackServerContext* const ctx_;
  RolloutFragment in_;
  QueuedFragment pending_;
  std::string actor_id_;
  uint64_t next_sequence_ = 0;
  std::shared_ptr<const LearnerMessage> out_;  // the message being written
  int64_t sent_version_ = -1;
  int64_t acked_ = -1;     // highest sequence the trainer is done with
  int64_t sent_ack_ = -1;  // highest sequence acknowledged to the actor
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
      queue_(std::max<size_t>(1, options_.queue_capacity)) {
  queue_.set_on_space([this] { OnQueueSpace(); });
}

LearnerService::~LearnerService() = default;

bool LearnerService::PopFragment(QueuedFragment* out, std::chrono::milliseconds timeout) {
  return queue_.PopFor(out, timeout);
}

void LearnerService::PublishWeights(const PolicyWeights& w) {
  auto msg = std::make_shared<LearnerMessage>();
  wire::ToProto(w, msg->mutable_weights());
  std::lock_guard<std::recursive_mutex> l(mu_);
  current_version_ = w.version;
  weights_msg_ = std::move(msg);
  for (SessionReactor* r : sessions_) r->MaybeWriteLocked();
}

void LearnerService::Ack(const std::string& actor_id, uint64_t sequence) {
  std::lock_guard<std::recursive_mutex> l(mu_);
  for (SessionReactor* r : sessions_) {
    if (r->actor_id() == actor_id) r->AckLocked(sequence);
  }
}

void LearnerService::BeginStop(const std::string& reason) {
  auto msg = std::make_shared<LearnerMessage>();
  msg->mutable_stop()->set_reason(reason);
  std::lock_guard<std::recursive_mutex> l(mu_);
  if (stop_msg_) return;
  stop_msg_ = std::move(msg);
  counters_.fragments_discarded += static_cast<int64_t>(queue_.Close());
  std::vector<SessionReactor*> parked;
  parked.swap(parked_);
  for (SessionReactor* r : parked) {
    if (sessions_.count(r)) {
      r->DrainLocked();
    }
  }
  for (SessionReactor* r : sessions_) r->MaybeWriteLocked();
}

void LearnerService::CancelAllSessions() {
  std::lock_guard<std::recursive_mutex> l(mu_);
  std::vector<SessionReactor*> all(sessions_.begin(), sessions_.end());
  for (SessionReactor* r : all)
    r->FinishLocked(grpc::Status(grpc::StatusCode::UNAVAILABLE, "learner shutting down"));
}

size_t LearnerService::NumSessions() const {
  std::lock_guard<std::recursive_mutex> l(mu_);
  return sessions_.size();
}

size_t LearnerService::NumRegisteredActors() const {
  std::lock_guard<std::recursive_mutex> l(mu_);
  return actors_.size();
}

bool LearnerService::AllActorsStopped() const {
  std::lock_guard<std::recursive_mutex> l(mu_);
  if (!stop_msg_ || !sessions_.empty()) return false;
  for (const auto& [id, info] : actors_) {
    if (!info.stopped) return false;
  }
  return true;
}

grpc::Status LearnerService::CheckToken(grpc::CallbackServerContext* ctx, const char* rpc) {
  if (options_.token.empty()) return grpc::Status::OK;
  const auto& md = ctx->client_metadata();
  const auto it = md.find(wire::kAuthMetadataKey);
  bool present = false;
  std::string_view given;
  if (it != md.end()) {
    const std::string_view v(it->second.data(), it->second.size());
    const std::string_view prefix(wire::kBearerPrefix);
    if (v.substr(0, prefix.size()) == prefix) {
      present = true;
      given = v.substr(prefix.size());
    }
  }
  if (present && wire::ConstantTimeEquals(given, options_.token)) return grpc::Status::OK;
  counters_.calls_unauthenticated++;
  int64_t suppressed = 0;
  if (auth_log_limiter_.Allow(LogLimiter::Clock::now(), &suppressed)) {
    spdlog::warn("refused {} from {}: {} (UNAUTHENTICATED){}", rpc, ctx->peer(),
                 present ? "wrong token" : "no token",
                 suppressed > 0
                     ? " [" + std::to_string(suppressed) + " more refused calls were not logged]"
                     : std::string());
  }
  return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                      present ? "wrong token: the actor's token differs from the learner's"
                              : "this learner requires a token (metadata 'authorization: Bearer "
                                "TOKEN'); give the actor --token-file FILE or COTRAIN_TOKEN");
}

void LearnerService::OnQueueSpace() {
  std::lock_guard<std::recursive_mutex> l(mu_);
  if (parked_.empty()) return;
  std::vector<SessionReactor*> parked;
  parked.swap(parked_);
  for (SessionReactor* r : parked) {
    if (sessions_.count(r)) r->TryPushLocked();
  }
}

void LearnerService::Unregister(SessionReactor* r, bool lost) {
  std::lock_guard<std::recursive_mutex> l(mu_);
  sessions_.erase(r);
  parked_.erase(std::remove(parked_.begin(), parked_.end(), r), parked_.end());
  if (r->stop_delivered()) {
    auto it = actors_.find(r->actor_id());
    if (it != actors_.end()) it->second.stopped = true;
  }
  if (!stop_msg_) {
    counters_.sessions_ended_early++;
    spdlog::warn("actor session '{}' ended before the stop ({}); training goes on with the others",
                 r->actor_id(), lost ? "cancelled or broken" : "closed by the actor");
  }
  if (lost) {
    counters_.sessions_lost++;
    spdlog::warn(
        "an actor session was lost (cancelled or broken connection); "
        "the fragment it was sending, if any, is lost");
  } else {
    counters_.sessions_closed++;
  }
}

void LearnerService::CountRefusal(const Status& s) {
  counters_.fragments_refused++;
  if (s.code() == StatusCode::kFailedPrecondition)
    counters_.refused_failed_precondition++;
  else
    counters_.refused_invalid_argument++;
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
    counters_.hellos_refused++;
    if (st.code() == StatusCode::kFailedPrecondition)
      counters_.refused_failed_precondition++;
    else
      counters_.refused_invalid_argument++;
    reactor->Finish(ToGrpc(st));
    return reactor;
  }
  std::string id;
  {
    std::lock_guard<std::recursive_mutex> l(mu_);
    if (stop_msg_) {  // the run is over: not registered, told to exit (HelloReply.finished_reason)
      counters_.hellos_after_stop++;
      spdlog::info("hello from {} ({}) after the run finished: told to stop", ctx->peer(),
                   req->actor_name());
      reply->set_run_id(options_.run_id);
      reply->set_protocol_version(kProtocolVersion);
      reply->set_finished_reason(stop_msg_->stop().reason().empty() ? "run finished"
                                                                    : stop_msg_->stop().reason());
      reactor->Finish(grpc::Status::OK);
      return reactor;
    }
    id = "actor-" + std::to_string(++next_actor_);
    ActorInfo info;
    info.name = req->actor_name();
    info.shapes = ShapesFor(options_.config, req->num_envs());
    info.seed = req->seed();
    actors_[id] = info;
  }
  counters_.hellos++;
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
  reply->set_policy_version(current_version_.load());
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
  return new SessionReactor(this, ctx);
}

std::unique_ptr<grpc::Server> StartServer(LearnerService* service, const std::string& listen,
                                          int max_message_mb, int* bound_port,
                                          const wire::ServerSecurity* security) {
  grpc::EnableDefaultHealthCheckService(true);
  grpc::ServerBuilder b;
  std::shared_ptr<grpc::ServerCredentials> creds = grpc::InsecureServerCredentials();
  if (security != nullptr && security->tls()) {
    grpc::SslServerCredentialsOptions opts(GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
    opts.pem_key_cert_pairs.push_back({security->tls_key_pem, security->tls_cert_pem});
    creds = grpc::SslServerCredentials(opts);
  }
  b.AddListeningPort(listen, creds, bound_port);
  b.RegisterService(service);
  const int bytes = max_message_mb * (1 << 20);
  b.SetMaxReceiveMessageSize(bytes);
  b.SetMaxSendMessageSize(bytes);
  // Keepalive: ping idle streams every 10 s, drop a peer that does not answer in 5 s; let actors
  // ping every 5 s or more often without being refused.
  b.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIME_MS, 10000);
  b.AddChannelArgument(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, 5000);
  b.AddChannelArgument(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  b.AddChannelArgument(GRPC_ARG_HTTP2_MIN_RECV_PING_INTERVAL_WITHOUT_DATA_MS, 4000);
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
  b.AddListeningPort(addr, grpc::InsecureServerCredentials(), bound_port);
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
