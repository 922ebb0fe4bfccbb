// The learner's gRPC service (callback API): Hello registers actors, one Session reactor per actor
// stream reads fragments into the bounded RolloutQueue and writes weight versions and Stop back.
// Torch-free: the trainer (learner_run.h) pops fragments and publishes weights through this class.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "common/config/config.h"
#include "common/rollout/fragment.h"
#include "common/rollout/weights.h"
#include "cotrain/v1/learner.grpc.pb.h"
#include "learner/server/log_limiter.h"
#include "learner/server/rollout_queue.h"
#include "learner/server/session_hub.h"
#include "learner/server/validate.h"
#include "proto/wire/security.h"

namespace cotrain::server {

struct ServiceOptions {
  Config config;              // the run's config; sent to actors as YAML
  std::string run_id;         // identity of this learner run
  size_t queue_capacity = 8;  // fragments
  // Shared token every Hello and Session must carry ("authorization: Bearer TOKEN"); "" = none.
  // Calls without it end with UNAUTHENTICATED before anything is read. The health service is
  // not part of this service and needs no token.
  std::string token;
};

class LearnerService final : public cotrain::v1::Learner::CallbackService {
 public:
  explicit LearnerService(ServiceOptions options);
  ~LearnerService() override;

  // --- trainer side ---
  bool PopFragment(QueuedFragment* out, std::chrono::milliseconds timeout) {
    return hub_.PopFragment(out, timeout);
  }
  // Makes `w` the current version and starts sending it to every session.
  void PublishWeights(const PolicyWeights& w);
  int64_t current_version() const { return hub_.current_version(); }
  // The trainer is done with the fragments of `actor_id` up to `sequence` (batched without
  // completing a batch, dropped, or trained on and the new weights published): lets that actor
  // sample its next fragment (flow control, HelloReply.max_unacked_fragments).
  void Ack(const std::string& actor_id, uint64_t sequence);
  // Sends Stop to every session (and to sessions opened later) and stops queueing fragments.
  void BeginStop(const std::string& reason);
  // Ends every remaining session (after BeginStop and a grace period).
  void CancelAllSessions();
  size_t NumSessions() const;
  size_t NumRegisteredActors() const;  // actors that passed Hello in this run
  // After BeginStop: true when no session is open and every actor registered by Hello in this
  // run has had Stop delivered on a session that then closed. False while some registered actor
  // might still come back (its session broke, or it has not opened one yet): the learner then
  // keeps answering for its grace period, so that a late actor is told to stop.
  bool AllActorsStopped() const;
  size_t QueueSize() const { return hub_.QueueSize(); }
  const ServiceCounters& counters() const { return hub_.counters(); }
  size_t max_message_bytes() const { return max_message_bytes_; }

  // --- gRPC side ---
  grpc::ServerUnaryReactor* Hello(grpc::CallbackServerContext* ctx,
                                  const cotrain::v1::HelloRequest* req,
                                  cotrain::v1::HelloReply* reply) override;
  grpc::ServerBidiReactor<cotrain::v1::RolloutFragment, cotrain::v1::LearnerMessage>* Session(
      grpc::CallbackServerContext* ctx) override;

 private:
  // OK when the call carries the right token (or no token is configured); else UNAUTHENTICATED,
  // counted and logged (rate-limited) with the peer address.
  grpc::Status CheckToken(grpc::CallbackServerContext* ctx, const char* rpc);

  const ServiceOptions options_;
  const std::string config_yaml_;
  const size_t max_message_bytes_;
  SessionHub hub_;  // everything the Session reactors share with this class
  LogLimiter auth_log_limiter_{10, std::chrono::seconds(60)};  // refused-token log lines
};

// Starts a server on `listen` (HOST:PORT; port 0 picks a free one) with the limits of the config:
// max message sizes, keepalive, the health service. `*bound_port` receives the port. With
// `security` and security->tls(), the port speaks TLS with that certificate (no client
// certificates; wire::ServerCredentialsFor); the token is LearnerService's (ServiceOptions::token).
std::unique_ptr<grpc::Server> StartServer(LearnerService* service, const std::string& listen,
                                          int max_message_mb, int* bound_port,
                                          const wire::ServerSecurity* security = nullptr);

// Starts a plaintext server on `addr` that serves only the standard grpc.health.v1.Health service
// (for probes that speak neither TLS nor tokens, e.g. a kubelet grpc probe); "cotrain.v1.Learner"
// and "" are SERVING. `*bound_port` receives the port.
std::unique_ptr<grpc::Server> StartHealthServer(const std::string& addr, int* bound_port);

}  // namespace cotrain::server
