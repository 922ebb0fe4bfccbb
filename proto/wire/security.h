// Transport security, all of it (docs/service.md, "Security"): the shared token and how it travels
// (call metadata: made here for the actor, checked here for the learner), loading TLS
// certificate/key files with errors that name the file, the learner's credentials, the gRPC
// channel and server credentials of both processes, the refusal of a token on the command line,
// and the rule that a non-loopback address needs TLS and a token (or an explicit --insecure).
// Used by both processes; torch-free; the only gRPC types are the credentials'.
#pragma once

#include <grpcpp/security/credentials.h>
#include <grpcpp/security/server_credentials.h>
#include <grpcpp/support/channel_arguments.h>

#include <cstddef>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <utility>

#include "common/util/status.h"

namespace cotrain::wire {

// Call metadata carrying the token: "authorization: Bearer <token>" (gRPC metadata keys are
// lower case).
inline constexpr char kAuthMetadataKey[] = "authorization";
inline constexpr char kBearerPrefix[] = "Bearer ";

// Call metadata of a Session: the actor_id that Hello returned.
inline constexpr char kActorIdMetadataKey[] = "cotrain-actor-id";
// The environment variable a token may come from (never a command-line argument: those show up
// in `ps` and shell histories).
inline constexpr char kTokenEnvVar[] = "COTRAIN_TOKEN";

// Token rules: after trimming surrounding whitespace (a trailing newline), 16 to 4096 characters,
// each printable ASCII other than space (what HTTP/2 metadata carries unchanged).
inline constexpr size_t kMinTokenChars = 16;
inline constexpr size_t kMaxTokenChars = 4096;

// Checks a token against the rules above; `source` names where it came from, for the message.
Status ValidateToken(std::string_view token, const std::string& source);

// The metadata entry an actor's call carries for `token`: {"authorization", "Bearer <token>"}.
std::pair<std::string, std::string> BearerMetadata(const std::string& token);

// What the learner makes of a call's "authorization" metadata.
enum class TokenCheck {
  kAccepted,  // the learner needs no token, or the value is "Bearer <its token>"
  kMissing,   // no "authorization" entry, or one that does not start with "Bearer "
  kWrong,     // "Bearer " followed by another token
};
// Checks `authorization` (the call's value, nullopt when it has none) against `token`, the
// learner's ("" = none required, everything is accepted). The comparison is ConstantTimeEquals.
TokenCheck CheckBearerToken(std::optional<std::string_view> authorization, std::string_view token);
// The message of the UNAUTHENTICATED status that refuses a kMissing or kWrong call.
std::string TokenRefusalMessage(TokenCheck check);

// Both binaries' answer to a token on the command line (a hidden --token flag that exists only to
// explain it): when `given` (the flag was on the command line, even empty), the error that names
// the safe ways, --token-file and COTRAIN_TOKEN; else OK.
Status RefuseTokenOnCommandLine(bool given);

// The token from `token_file` when it is non-empty, else from `env_value` (the value of
// COTRAIN_TOKEN, nullptr when unset), else "" (no token). A file readable by group or others is
// accepted with a warning. Errors name the file or the variable.
Result<std::string> LoadToken(const std::string& token_file, const char* env_value);

// Reads a file of at most `max_bytes`; errors say `what` the file is and name its path.
Result<std::string> ReadSmallFile(const std::string& path, size_t max_bytes,
                                  const std::string& what);

// Reads a PEM file of one or more X.509 certificates and checks that each parses (OpenSSL).
// Returns the file's text. `what` names the flag, e.g. "--tls-cert".
Result<std::string> ReadCertificatesPem(const std::string& path, const std::string& what);
// Reads a PEM private key and checks that it parses (unencrypted keys only).
Result<std::string> ReadPrivateKeyPem(const std::string& path, const std::string& what);
// Checks that the key belongs to the first certificate of `cert_pem`.
Status CheckKeyMatchesCertificate(const std::string& cert_pem, const std::string& key_pem,
                                  const std::string& cert_path, const std::string& key_path);

// Equality whose running time depends only on the length of `expected`, not on where `given`
// first differs (so a network peer cannot find the token byte by byte by timing).
bool ConstantTimeEquals(std::string_view given, std::string_view expected);

// What StartServer needs; every field empty means plaintext without a token.
struct ServerSecurity {
  std::string tls_cert_pem;  // the learner's certificate chain, PEM
  std::string tls_key_pem;   // its private key, PEM
  std::string token;         // shared token every Hello/Session must carry; "" = none
  bool tls() const { return !tls_cert_pem.empty(); }
};

// The learner's command-line view of security.
struct SecurityFlags {
  std::string listen;               // --listen HOST:PORT
  std::string tls_cert_file;        // --tls-cert
  std::string tls_key_file;         // --tls-key
  std::string token_file;           // --token-file
  const char* env_token = nullptr;  // value of COTRAIN_TOKEN, nullptr when unset
  bool insecure = false;            // --insecure
};

// The host part of a gRPC listen address: "H:P" -> H, "[V6]:P" -> V6, "unix:..." -> "unix:".
// Errors for an address without a port or an unbracketed IPv6 address.
Result<std::string> ListenHost(const std::string& listen);
// IsLoopbackHost: common/util/host_port.h.
// The rule: a non-loopback `listen` needs TLS and a token unless `insecure`. Loopback addresses
// may use any combination (scripts/train.sh runs on 127.0.0.1 in plaintext).
Status CheckListenPolicy(const std::string& listen, bool tls, bool token, bool insecure);

// Reads and checks the files (certificate and key must both be given, parse, and match), loads
// the token (file, else COTRAIN_TOKEN) and applies CheckListenPolicy. Errors name the file or flag.
Result<ServerSecurity> LoadServerSecurity(const SecurityFlags& flags);

// The learner's listening-port credentials: TLS with the certificate and key of `security` (no
// client certificates; the token is checked per call, CheckBearerToken), or plaintext when
// `security` is nullptr or has no certificate (the plaintext health port passes nullptr).
std::shared_ptr<grpc::ServerCredentials> ServerCredentialsFor(const ServerSecurity* security);

// The actor's channel credentials: plaintext when `tls_ca_pem` is "", else TLS verifying the
// learner's certificate against these PEM CA certificates and, when `tls_server_name` is not "",
// for that name instead of the target's host (set as an SSL target name override on `args`).
std::shared_ptr<grpc::ChannelCredentials> ChannelCredentialsFor(const std::string& tls_ca_pem,
                                                                const std::string& tls_server_name,
                                                                grpc::ChannelArguments* args);

}  // namespace cotrain::wire
