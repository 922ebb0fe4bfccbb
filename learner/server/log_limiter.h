// The learner's transport security (docs/service.md, "Security"): TLS credentials and the shared
// token loaded from files, the rule that a non-loopback address needs TLS and a token (or an
// explicit --insecure), and a rate limit for the log lines of refused calls. Torch-free.
#pragma once

#include <chrono>
#include <cstdint>
#include <mutex>
#include <string>

#include "common/util/status.h"

namespace cotrain::server {

// What StartServer needs; every field empty means plaintext without a token.
struct ServerSecurity {
  std::string tls_cert_pem;  // the learner's certificate chain, PEM
  std::string tls_key_pem;   // its private key, PEM
  std::string token;         // shared token every Hello/Session must carry; "" = none
  bool tls() const { return !tls_cert_pem.empty(); }
};

// The learner's command-line view of security.
struct SecurityFlags {
  std::string listen;        // --listen HOST:PORT
  std::string tls_cert_file;  // --tls-cert
  std::string tls_key_file;   // --tls-key
  std::string token_file;     // --token-file
  const char* env_token = nullptr;  // value of COTRAIN_TOKEN, nullptr when unset
  bool insecure = false;      // --insecure
};

// The host part of a gRPC listen address: "H:P" -> H, "[V6]:P" -> V6, "unix:..." -> "unix:".
// Errors for an address without a port or an unbracketed IPv6 address.
Result<std::string> ListenHost(const std::string& listen);
// True for 127.0.0.0/8, ::1 (also as ::ffff:127.x.y.z), "localhost" and unix sockets.
bool IsLoopbackHost(const std::string& host);
// The rule: a non-loopback `listen` needs TLS and a token unless `insecure`. Loopback addresses
// may use any combination (scripts/train.sh runs on 127.0.0.1 in plaintext).
Status CheckListenPolicy(const std::string& listen, bool tls, bool token, bool insecure);

// Reads and checks the files (certificate and key must both be given, parse, and match), loads
// the token (file, else COTRAIN_TOKEN) and applies CheckListenPolicy. Errors name the file or flag.
Result<ServerSecurity> LoadServerSecurity(const SecurityFlags& flags);

// Allows at most `burst` events per `window`; counts the rest. Thread-safe. Time is passed in
// so that tests need no clock.
class LogLimiter {
 public:
  using Clock = std::chrono::steady_clock;
  LogLimiter(int burst, Clock::duration window) : burst_(burst), window_(window) {}
  // True if this event may be logged. `*suppressed_before` receives the number of events refused
  // since the last allowed one (to say "N more not logged"), when allowed.
  bool Allow(Clock::time_point now, int64_t* suppressed_before);

 private:
  const int burst_;
  const Clock::duration window_;
  std::mutex mu_;
  Clock::time_point window_start_{};  // guarded by mu_
  int in_window_ = 0;                 // guarded by mu_
  int64_t suppressed_ = 0;            // guarded by mu_
  bool started_ = false;              // guarded by mu_
};

}  // namespace cotrain::server
