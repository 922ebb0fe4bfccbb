// Transport security shared by the learner and the actors (docs/service.md, "Security"): the shared
// token and how it travels (call metadata), and loading TLS certificate/key files with errors that
// name the file. Torch-free; no gRPC types.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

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

// The token from `token_file` when it is non-empty, else from `env_value` (the value of
// COTRAIN_TOKEN, nullptr when unset), else "" (no token). A file readable by group or others is
// accepted with a warning. Errors name the file or the variable.
Result<std::string> LoadToken(const std::string& token_file, const char* env_value);

// Reads a file of at most `max_bytes`; errors say `what` the file is and name its path.
Result<std::string> ReadSmallFile(const std::string& path, size_t max_bytes, const std::string& what);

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

}  // namespace cotrain::wire
