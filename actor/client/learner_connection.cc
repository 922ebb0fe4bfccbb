#include "actor/client/learner_connection.h"

#include <prometheus/gauge.h>
#include <prometheus/registry.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <thread>

#include "common/util/host_port.h"
#include "proto/wire/protocol.h"
#include "proto/wire/security.h"

namespace cotrain::actor {
namespace {

namespace v1 = cotrain::v1;

// First retry delay after a failed Hello, and the pause before Hello after a broken session, s.
constexpr double kInitialBackoffS = 0.1;
// An unreachable learner is logged on the first failed Hello and then on every this many.
constexpr int kUnreachableLogEvery = 10;

// Sleeps up to `seconds`, waking early (within 20 ms) when stopped.
void Nap(const ActorOptions& o, double seconds) {
  const auto end = std::chrono::steady_clock::now() + std::chrono::duration<double>(seconds);
  while (!Stopped(o) && std::chrono::steady_clock::now() < end) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
}

std::shared_ptr<grpc::Channel> MakeChannel(const ActorOptions& o, const std::string& target) {
  grpc::ChannelArguments args;
  const int bytes = o.max_message_mb * (1 << 20);
  args.SetMaxReceiveMessageSize(bytes);
  args.SetMaxSendMessageSize(bytes);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, wire::kActorPingMs);
  args.SetInt(GRPC_ARG_KEEPALIVE_TIMEOUT_MS, wire::kPingTimeoutMs);
  args.SetInt(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  args.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  args.SetInt(GRPC_ARG_INITIAL_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MIN_RECONNECT_BACKOFF_MS, 100);
  args.SetInt(GRPC_ARG_MAX_RECONNECT_BACKOFF_MS, static_cast<int>(o.max_backoff_s * 1000));
  std::shared_ptr<grpc::ChannelCredentials> creds =
      wire::ChannelCredentialsFor(o.tls_ca_pem, o.tls_server_name, &args);
  return grpc::CreateCustomChannel(target, creds, args);
}

// The name TLS checks by default: the host of HOST:PORT (the one address rule, host_port.h).
std::string HostOf(const std::string& address) {
  const Result<HostPort> hp = ParseHostPort(address, "--learner");
  return hp.ok() ? hp->host : address;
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

}  // namespace

bool IsRefusal(const grpc::Status& st) {
  return st.error_code() == grpc::StatusCode::INVALID_ARGUMENT ||
         st.error_code() == grpc::StatusCode::FAILED_PRECONDITION;
}

bool Stopped(const ActorOptions& o) { return o.stop != nullptr && o.stop->load(); }

LearnerConnection::LearnerConnection(const ActorOptions& o) : o_(o) {
  addresses_.push_back(o_.learner);
  addresses_.insert(addresses_.end(), o_.other_learners.begin(), o_.other_learners.end());
  UseAddress(0);
}

SessionStream::Metadata LearnerConnection::CallMetadata() const {
  if (o_.token.empty()) return {};
  return {wire::BearerMetadata(o_.token)};
}

void LearnerConnection::AfterBrokenSession() {
  if (current_ != 0) UseAddress(0);
  Nap(o_, kInitialBackoffS);
}

void LearnerConnection::UseAddress(size_t index) {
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
  stub_ = v1::Learner::NewStub(MakeChannel(o_, address()));
}

// After failover_s without an answer from the current address, the next one (round robin).
void LearnerConnection::MaybeFailOver(Clock::time_point* unreachable_since) {
  if (addresses_.size() < 2) return;
  const double s = std::chrono::duration<double>(Clock::now() - *unreachable_since).count();
  if (s < o_.failover_s) return;
  const std::string from = address();
  UseAddress((current_ + 1) % addresses_.size());
  spdlog::warn("actor {}: learner {} unreachable for {:.1f} s; moving to {}", o_.name, from, s,
               address());
  *unreachable_since = Clock::now();
}

std::optional<int> LearnerConnection::Connect(v1::HelloReply* reply) {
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
      spdlog::info("actor {}: learner {} not reachable ({}); retrying", o_.name, address(),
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
double LearnerConnection::RemainingS(Clock::time_point since) const {
  if (o_.give_up_s <= 0) return std::numeric_limits<double>::infinity();
  const double used = std::chrono::duration<double>(Clock::now() - since).count();
  return std::max(o_.give_up_s - used, 0.0) + 0.02;
}

// Hello; with TLS, a Hello that only timed out waiting for the channel is repeated failing
// fast, since only such a call carries the connection's last error (e.g. the TLS handshake's).
grpc::Status LearnerConnection::HelloWithReason(v1::HelloReply* reply) {
  const grpc::Status st = Hello(reply, /*wait_for_ready=*/true);
  if (st.ok() || o_.tls_ca_pem.empty() ||
      (st.error_code() != grpc::StatusCode::DEADLINE_EXCEEDED &&
       st.error_code() != grpc::StatusCode::UNAVAILABLE)) {
    return st;
  }
  reply->Clear();
  return Hello(reply, /*wait_for_ready=*/false);
}

grpc::Status LearnerConnection::Hello(v1::HelloReply* reply, bool wait_for_ready) {
  grpc::ClientContext ctx;
  ctx.set_deadline(std::chrono::system_clock::now() +
                   std::chrono::duration_cast<std::chrono::system_clock::duration>(
                       std::chrono::duration<double>(std::min(o_.hello_deadline_s, call_cap_s_))));
  ctx.set_wait_for_ready(wait_for_ready);
  for (const auto& [key, value] : CallMetadata()) ctx.AddMetadata(key, value);
  v1::HelloRequest req;
  req.set_protocol_version(wire::kProtocolVersion);
  req.set_actor_name(o_.name);
  req.set_num_envs(o_.envs);
  req.set_seed(o_.seed);
  req.set_build(std::string("cotrain-actor ") + __DATE__ + " " + __TIME__);
  return stub_->Hello(&ctx, req, reply);
}

// The exit code for a failed Hello that retrying cannot fix (logged), else nullopt.
std::optional<int> LearnerConnection::FinalHelloFailure(const grpc::Status& st) const {
  if (st.error_code() == grpc::StatusCode::UNAUTHENTICATED) {
    spdlog::error("actor {}: the learner refused our token: {} (exit {})", o_.name,
                  st.error_message(), kExitUnauthenticated);
    return kExitUnauthenticated;
  }
  if (!o_.tls_ca_pem.empty() && IsCertificateFailure(st)) {
    spdlog::error(
        "actor {}: the learner {} is not trusted: its TLS certificate does not verify "
        "against --tls-ca or does not name '{}' (--tls-server-name): {} (exit {})",
        o_.name, address(), o_.tls_server_name.empty() ? HostOf(address()) : o_.tls_server_name,
        st.error_message(), kExitTlsFailed);
    return kExitTlsFailed;
  }
  if (IsRefusal(st)) {
    spdlog::error("actor {}: the learner refused Hello: {}", o_.name, st.error_message());
    return kExitRefused;
  }
  return std::nullopt;
}

bool LearnerConnection::GaveUp(Clock::time_point unconnected_since) const {
  if (o_.give_up_s <= 0) return false;
  const double s = std::chrono::duration<double>(Clock::now() - unconnected_since).count();
  if (s <= o_.give_up_s) return false;
  spdlog::error("actor {}: no learner at {} for {:.1f} s (--give-up-after); exit {}", o_.name,
                addresses_.size() == 1
                    ? address()
                    : "any of the " + std::to_string(addresses_.size()) + " addresses",
                s, kExitGaveUp);
  return true;
}

}  // namespace cotrain::actor
