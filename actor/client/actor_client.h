// The actor's side of the cotrain.v1 protocol: Hello with retry and backoff, then one Session
// stream that sends a fragment of L steps of E env copies at a time (sampled by actor/sampler.h)
// and applies the newest weight version between fragments. Reconnects by itself when the learner
// goes away; returns when the learner says Stop (or, at Hello, that the run already finished) or
// when *stop becomes true. With a CA the channel is TLS and the learner's certificate is verified;
// with a token every call carries "authorization: Bearer TOKEN" (docs/service.md, "Security").
#pragma once

#include <atomic>
#include <cstdint>
#include <string>

namespace cotrain::actor {

struct ActorOptions {
  std::string learner = "127.0.0.1:50051";  // HOST:PORT
  int envs = 64;                            // E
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

// Runs until Stop. Thread-safe only in the sense that several instances may run in one process.
int RunActor(const ActorOptions& options, ActorStats* stats = nullptr);

}  // namespace cotrain::actor
