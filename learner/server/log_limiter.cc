#include "learner/server/security.h"

#include <arpa/inet.h>

#include <algorithm>
#include <cctype>
#include <cstring>

#include "proto/wire/auth.h"

namespace cotrain::server {

Result<std::string> ListenHost(const std::string& listen) {
  if (listen.rfind("unix:", 0) == 0 || listen.rfind("unix-abstract:", 0) == 0) return std::string("unix:");
  std::string host;
  std::string port;
  if (!listen.empty() && listen[0] == '[') {
    const size_t close = listen.find(']');
    if (close == std::string::npos || close + 1 >= listen.size() || listen[close + 1] != ':') {
      return InvalidArgument("--listen '" + listen + "': expected [IPV6]:PORT");
    }
    host = listen.substr(1, close - 1);
    port = listen.substr(close + 2);
  } else {
    const size_t colon = listen.rfind(':');
    if (colon == std::string::npos) {
      return InvalidArgument("--listen '" + listen + "': expected HOST:PORT");
    }
    host = listen.substr(0, colon);
    port = listen.substr(colon + 1);
    if (host.find(':') != std::string::npos) {
      return InvalidArgument("--listen '" + listen + "': write an IPv6 address as [ADDRESS]:PORT");
    }
  }
  if (port.empty() || port.size() > 5 ||
      !std::all_of(port.begin(), port.end(), [](unsigned char c) { return std::isdigit(c); }) ||
      std::stoi(port) > 65535) {
    return InvalidArgument("--listen '" + listen + "': the port must be a number in [0, 65535]");
  }
  return host;
}

bool IsLoopbackHost(const std::string& host) {
  if (host == "unix:") return true;
  std::string lower = host;
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (lower == "localhost") return true;
  in_addr v4{};
  if (inet_pton(AF_INET, host.c_str(), &v4) == 1) {
    return (ntohl(v4.s_addr) >> 24) == 127;
  }
  in6_addr v6{};
  if (inet_pton(AF_INET6, host.c_str(), &v6) == 1) {
    static const unsigned char kLoop[16] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1};
    if (std::memcmp(v6.s6_addr, kLoop, 16) == 0) return true;
    static const unsigned char kMapped[12] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xff, 0xff};
    return std::memcmp(v6.s6_addr, kMapped, 12) == 0 && v6.s6_addr[12] == 127;
  }
  return false;  // a host name other than localhost, or an empty host (all interfaces)
}

Status CheckListenPolicy(const std::string& listen, bool tls, bool token, bool insecure) {
  Result<std::string> host = ListenHost(listen);
  if (!host.ok()) return host.status();
  if (IsLoopbackHost(*host) || insecure || (tls && token)) return OkStatus();
  std::string missing = !tls && !token ? "TLS (--tls-cert, --tls-key) and a token (--token-file or "
                                         "COTRAIN_TOKEN)"
                        : !tls         ? "TLS (--tls-cert, --tls-key)"
                                       : "a token (--token-file or COTRAIN_TOKEN)";
  return FailedPrecondition("refusing to listen on non-loopback address '" + listen + "' without " +
                            missing + ": anyone who can reach it could feed the run data. Make "
                            "certificates and a token with scripts/make_certs.sh, or pass "
                            "--insecure to accept the risk explicitly");
}

Result<ServerSecurity> LoadServerSecurity(const SecurityFlags& f) {
  ServerSecurity s;
  if (f.tls_cert_file.empty() != f.tls_key_file.empty()) {
    return InvalidArgument(f.tls_cert_file.empty() ? "--tls-key given without --tls-cert"
                                                   : "--tls-cert given without --tls-key");
  }
  if (!f.tls_cert_file.empty()) {
    Result<std::string> cert = wire::ReadCertificatesPem(f.tls_cert_file, "--tls-cert");
    if (!cert.ok()) return cert.status();
    Result<std::string> key = wire::ReadPrivateKeyPem(f.tls_key_file, "--tls-key");
    if (!key.ok()) return key.status();
    COTRAIN_RETURN_IF_ERROR(
        wire::CheckKeyMatchesCertificate(*cert, *key, f.tls_cert_file, f.tls_key_file));
    s.tls_cert_pem = std::move(*cert);
    s.tls_key_pem = std::move(*key);
  }
  Result<std::string> token = wire::LoadToken(f.token_file, f.env_token);
  if (!token.ok()) return token.status();
  s.token = std::move(*token);
  COTRAIN_RETURN_IF_ERROR(CheckListenPolicy(f.listen, s.tls(), !s.token.empty(), f.insecure));
  return s;
}

bool LogLimiter::Allow(Clock::time_point now, int64_t* suppressed_before) {
  std::lock_guard<std::mutex> l(mu_);
  if (!started_ || now - window_start_ >= window_) {
    started_ = true;
    window_start_ = now;
    in_window_ = 0;
  }
  if (in_window_ >= burst_) {
    ++suppressed_;
    return false;
  }
  ++in_window_;
  if (suppressed_before) *suppressed_before = suppressed_;
  suppressed_ = 0;
  return true;
}

}  // namespace cotrain::server
