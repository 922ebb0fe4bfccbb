#include "proto/wire/security.h"

#include <arpa/inet.h>
#include <grpc/grpc_security_constants.h>
#include <openssl/bio.h>
#include <openssl/err.h>
#include <openssl/evp.h>
#include <openssl/pem.h>
#include <openssl/x509.h>
#include <spdlog/spdlog.h>
#include <sys/stat.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <memory>
#include <sstream>

#include "common/util/host_port.h"

namespace cotrain::wire {
namespace {

constexpr size_t kMaxPemBytes = 1 << 20;  // certificate chains and keys are a few KiB

std::string Trim(std::string_view s) {
  size_t b = 0, e = s.size();
  while (b < e && (s[b] == ' ' || s[b] == '\t' || s[b] == '\r' || s[b] == '\n')) ++b;
  while (e > b && (s[e - 1] == ' ' || s[e - 1] == '\t' || s[e - 1] == '\r' || s[e - 1] == '\n'))
    --e;
  return std::string(s.substr(b, e - b));
}

// The newest OpenSSL error as text, and clears the queue.
std::string OpenSslError() {
  const unsigned long e = ERR_get_error();
  ERR_clear_error();
  if (e == 0) return "no PEM data";
  char buf[256];
  ERR_error_string_n(e, buf, sizeof(buf));
  return buf;
}

struct BioFree {
  void operator()(BIO* b) const { BIO_free(b); }
};
struct X509Free {
  void operator()(X509* x) const { X509_free(x); }
};
struct PkeyFree {
  void operator()(EVP_PKEY* k) const { EVP_PKEY_free(k); }
};
using BioPtr = std::unique_ptr<BIO, BioFree>;
using X509Ptr = std::unique_ptr<X509, X509Free>;
using PkeyPtr = std::unique_ptr<EVP_PKEY, PkeyFree>;

BioPtr MemBio(const std::string& s) {
  return BioPtr(BIO_new_mem_buf(s.data(), static_cast<int>(s.size())));
}

// No passphrase prompt on the terminal: an encrypted key is an error.
int NoPassword(char*, int, int, void*) { return -1; }

}  // namespace

std::pair<std::string, std::string> BearerMetadata(const std::string& token) {
  return {kAuthMetadataKey, kBearerPrefix + token};
}

TokenCheck CheckBearerToken(std::optional<std::string_view> authorization, std::string_view token) {
  if (token.empty()) return TokenCheck::kAccepted;
  const std::string_view prefix(kBearerPrefix);
  if (!authorization || authorization->substr(0, prefix.size()) != prefix) {
    return TokenCheck::kMissing;
  }
  return ConstantTimeEquals(authorization->substr(prefix.size()), token) ? TokenCheck::kAccepted
                                                                         : TokenCheck::kWrong;
}

std::string TokenRefusalMessage(TokenCheck check) {
  return check == TokenCheck::kWrong
             ? "wrong token: the actor's token differs from the learner's"
             : "this learner requires a token (metadata 'authorization: Bearer TOKEN'); give the "
               "actor --token-file FILE or COTRAIN_TOKEN";
}

Status RefuseTokenOnCommandLine(bool given) {
  if (!given) return OkStatus();
  return InvalidArgument(
      "--token is not accepted: a token on the command line is visible to every user (ps, /proc, "
      "shell history); put it in a file (--token-file, mode 0600) or in the environment variable "
      "COTRAIN_TOKEN");
}

Status ValidateToken(std::string_view token, const std::string& source) {
  if (token.size() < kMinTokenChars) {
    return InvalidArgument("the token from " + source + " has " + std::to_string(token.size()) +
                           " characters; at least " + std::to_string(kMinTokenChars) +
                           " are required (scripts/make_certs.sh makes one of 64)");
  }
  if (token.size() > kMaxTokenChars) {
    return InvalidArgument("the token from " + source + " is longer than " +
                           std::to_string(kMaxTokenChars) + " characters");
  }
  for (size_t i = 0; i < token.size(); ++i) {
    const unsigned char c = static_cast<unsigned char>(token[i]);
    if (c < 0x21 || c > 0x7e) {
      return InvalidArgument("the token from " + source +
                             " has a character that is not printable "
                             "ASCII (or a space) at position " +
                             std::to_string(i));
    }
  }
  return OkStatus();
}

Result<std::string> ReadSmallFile(const std::string& path, size_t max_bytes,
                                  const std::string& what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    return NotFound("cannot read " + what + " file '" + path + "': " + std::strerror(errno));
  }
  std::string data;
  char buf[4096];
  while (in.read(buf, sizeof(buf)) || in.gcount() > 0) {
    data.append(buf, static_cast<size_t>(in.gcount()));
    if (data.size() > max_bytes) {
      return InvalidArgument(what + " file '" + path + "' is larger than " +
                             std::to_string(max_bytes) + " bytes");
    }
  }
  if (in.bad()) return DataLoss("error reading " + what + " file '" + path + "'");
  return data;
}

Result<std::string> LoadToken(const std::string& token_file, const char* env_value) {
  std::string token;
  std::string source;
  if (!token_file.empty()) {
    source = "--token-file '" + token_file + "'";
    Result<std::string> data = ReadSmallFile(token_file, kMaxTokenChars + 64, "token");
    if (!data.ok()) return data.status();
    struct stat st {};
    if (stat(token_file.c_str(), &st) == 0 && (st.st_mode & 077) != 0) {
      spdlog::warn("token file '{}' is readable by group or others (mode {:o}); chmod 600 it",
                   token_file, st.st_mode & 0777);
    }
    token = Trim(*data);
  } else if (env_value != nullptr) {
    source = std::string("the environment variable ") + kTokenEnvVar;
    token = Trim(env_value);
  } else {
    return std::string();
  }
  COTRAIN_RETURN_IF_ERROR(ValidateToken(token, source));
  return token;
}

Result<std::string> ReadCertificatesPem(const std::string& path, const std::string& what) {
  Result<std::string> pem = ReadSmallFile(path, kMaxPemBytes, what + " certificate");
  if (!pem.ok()) return pem.status();
  BioPtr bio = MemBio(*pem);
  int n = 0;
  ERR_clear_error();
  while (true) {
    X509Ptr cert(PEM_read_bio_X509(bio.get(), nullptr, NoPassword, nullptr));
    if (!cert) break;
    ++n;
  }
  // The loop ends with "no start line" at the end of the data; anything else is a broken block.
  const unsigned long e = ERR_peek_last_error();
  const bool clean_end = e == 0 || ERR_GET_REASON(e) == PEM_R_NO_START_LINE;
  if (n == 0 || !clean_end) {
    const std::string why = n == 0 && clean_end ? "no PEM certificate in it" : OpenSslError();
    ERR_clear_error();
    return InvalidArgument(what + " file '" + path + "' is not a valid PEM certificate: " + why);
  }
  ERR_clear_error();
  return *pem;
}

Result<std::string> ReadPrivateKeyPem(const std::string& path, const std::string& what) {
  Result<std::string> pem = ReadSmallFile(path, kMaxPemBytes, what + " private key");
  if (!pem.ok()) return pem.status();
  BioPtr bio = MemBio(*pem);
  ERR_clear_error();
  PkeyPtr key(PEM_read_bio_PrivateKey(bio.get(), nullptr, NoPassword, nullptr));
  if (!key) {
    return InvalidArgument(what + " file '" + path +
                           "' is not a valid unencrypted PEM private key: " + OpenSslError());
  }
  return *pem;
}

Status CheckKeyMatchesCertificate(const std::string& cert_pem, const std::string& key_pem,
                                  const std::string& cert_path, const std::string& key_path) {
  BioPtr cb = MemBio(cert_pem), kb = MemBio(key_pem);
  X509Ptr cert(PEM_read_bio_X509(cb.get(), nullptr, NoPassword, nullptr));
  PkeyPtr key(PEM_read_bio_PrivateKey(kb.get(), nullptr, NoPassword, nullptr));
  ERR_clear_error();
  if (!cert || !key)
    return InvalidArgument("cannot parse '" + cert_path + "' or '" + key_path + "'");
  if (X509_check_private_key(cert.get(), key.get()) != 1) {
    ERR_clear_error();
    return InvalidArgument("the private key '" + key_path +
                           "' does not belong to the certificate '" + cert_path + "'");
  }
  return OkStatus();
}

bool ConstantTimeEquals(std::string_view given, std::string_view expected) {
  volatile unsigned char diff = given.size() == expected.size() ? 0 : 1;
  for (size_t i = 0; i < expected.size(); ++i) {
    const unsigned char g = i < given.size() ? static_cast<unsigned char>(given[i]) : 0;
    diff = diff | (g ^ static_cast<unsigned char>(expected[i]));
  }
  return diff == 0;
}

Result<std::string> ListenHost(const std::string& listen) {
  if (listen.rfind("unix:", 0) == 0 || listen.rfind("unix-abstract:", 0) == 0)
    return std::string("unix:");
  // The one rule of every address flag (common/util/host_port.h).
  Result<HostPort> hp = ParseHostPort(listen, "--listen");
  if (!hp.ok()) return hp.status();
  return hp->host;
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
                            missing +
                            ": anyone who can reach it could feed the run data. Make "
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
    Result<std::string> cert = ReadCertificatesPem(f.tls_cert_file, "--tls-cert");
    if (!cert.ok()) return cert.status();
    Result<std::string> key = ReadPrivateKeyPem(f.tls_key_file, "--tls-key");
    if (!key.ok()) return key.status();
    COTRAIN_RETURN_IF_ERROR(
        CheckKeyMatchesCertificate(*cert, *key, f.tls_cert_file, f.tls_key_file));
    s.tls_cert_pem = std::move(*cert);
    s.tls_key_pem = std::move(*key);
  }
  Result<std::string> token = LoadToken(f.token_file, f.env_token);
  if (!token.ok()) return token.status();
  s.token = std::move(*token);
  COTRAIN_RETURN_IF_ERROR(CheckListenPolicy(f.listen, s.tls(), !s.token.empty(), f.insecure));
  return s;
}

std::shared_ptr<grpc::ServerCredentials> ServerCredentialsFor(const ServerSecurity* security) {
  if (security == nullptr || !security->tls()) return grpc::InsecureServerCredentials();
  grpc::SslServerCredentialsOptions opts(GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE);
  opts.pem_key_cert_pairs.push_back({security->tls_key_pem, security->tls_cert_pem});
  return grpc::SslServerCredentials(opts);
}

std::shared_ptr<grpc::ChannelCredentials> ChannelCredentialsFor(const std::string& tls_ca_pem,
                                                                const std::string& tls_server_name,
                                                                grpc::ChannelArguments* args) {
  if (tls_ca_pem.empty()) return grpc::InsecureChannelCredentials();
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = tls_ca_pem;
  if (!tls_server_name.empty()) args->SetSslTargetNameOverride(tls_server_name);
  return grpc::SslCredentials(ssl);
}

}  // namespace cotrain::wire
