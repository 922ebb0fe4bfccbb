// The actor's side of the cotrain.v1 protocol: Hello with retry and backoff, then one Session
// stream that sends a fragment of L steps of E env copies at a time (sampled by actor/sampler.h)
// and applies the newest weight version between fragments. Reconnects by itself when the learner
// goes away; returns when the learner says Stop (or, at Hello, that the run already finished) or
// when *stop becomes true. With a CA the channel is TLS and the learner's certificate is verified;
// with a token every call carries "authorization: Bearer TOKEN" (docs/service.md, "Security").
// With learner ranks (docs/cluster.md) the actor knows every rank's address: it feeds its home
// rank and moves to the next address in the list when that one stays unreachable.
#pragma once

#include <atomic>
#include <cstdint>
#include <string>
#include <vector>

namespace prometheus {
class Registry;
}  // namespace prometheus

namespace cotrain::actor {

struct ActorOptions {
  std::string learner = "127.0.0.1:50051";  // HOST:PORT of the home learner (rank)
  // Further learner ranks' addresses, tried in this order (after the home one, round robin) when
  // the current one has been unreachable for failover_s. Empty: the home learner only.
  std::vector<std::string> other_learners;
  // Unreachable this long -> the next address, s. Longer than a restart of the learner group
  // takes, so that actors return to their home rank (a rank without actors stalls the group).
  double failover_s = 60.0;
  int envs = 64;  // E
  uint64_t seed = 0;
  std::string name;               // for the learner's logs; default "host:pid"
  int max_message_mb = 64;        // receive/send limit until the learner's value is known, MiB
  double hello_deadline_s = 5.0;  // deadline of one Hello call, s
  double max_backoff_s = 2.0;     // retry delay grows 0.1 s, 0.2 s, ... up to this, s
  double give_up_s = 0.0;         // 0: retry forever; else exit 3 after this long unconnected, s
  std::string tls_ca_pem;         // PEM CA certificates to verify the learner with; "" = plaintext
  std::string tls_server_name;    // name checked in the learner's certificate; "" = the host of
                                  // `learner`
  std::string token;              // shared token sent with every call; "" = none
  const std::atomic<bool>* stop = nullptr;  // set by a signal handler or a test
  // Where the actor's Prometheus metrics go (cotrain_actor_*, docs/metrics.md: fragments, env
  // steps and weight updates so far, sessions, connected, the sampling time per fragment, the
  // learner in use); nullptr = none. Not owned; outlives RunActor.
  prometheus::Registry* metrics = nullptr;
};

// Process exit codes.
inline constexpr int kExitOk = 0;       // Stop from the learner, or *stop
inline constexpr int kExitRefused = 2;  // the learner refused us permanently (protocol, shapes)
inline constexpr int kExitGaveUp = 3;   // could not reach a learner within give_up_s
inline constexpr int kExitUnauthenticated = 4;  // the learner refused our token (UNAUTHENTICATED)
inline constexpr int kExitTlsFailed = 5;  // the learner's certificate did not verify (CA, name)

struct ActorStats {
  int64_t fragments_sent = 0;
  int64_t steps_sent = 0;
  int64_t weight_updates = 0;
  int64_t sessions = 0;
};

// The learner addresses in the order an actor tries them, home first: `addresses` rotated so that
// addresses[start] leads. start < 0 picks it from a hash (FNV-1a) of `name`, so that replicas
// that share one list spread over the ranks; a start >= the size is taken modulo it. Empty
// `addresses` give an empty result.
std::vector<std::string> LearnerOrder(const std::vector<std::string>& addresses, int start,
                                      const std::string& name);

// The actor's default name, "host:pid".
std::string DefaultActorName();

// A seed for an actor started without --seed: from the pid, the clock and the host name, so that
// actors started by hand at once, or on several hosts, sample different episodes.
uint64_t DistinctSeed();

// Runs until Stop. Thread-safe only in the sense that several instances may run in one process.
int RunActor(const ActorOptions& options, ActorStats* stats = nullptr);

}  // namespace cotrain::actor
