// Test helpers for the security tests: certificates and tokens made at test time by
// scripts/make_certs.sh (the tests run in the project's root directory), and small file helpers.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include "tests/testing/process.h"

namespace cotrain::testing {

namespace fs = std::filesystem;

using testproc::Slurp;
using testproc::TempDir;

inline void WriteFile(const fs::path& p, const std::string& text) {
  std::ofstream(p, std::ios::binary) << text;
}

// Runs scripts/make_certs.sh into `dir` (with extra arguments); returns its exit status. Its
// output goes to dir/make_certs.log.
inline int MakeCerts(const fs::path& dir, const std::string& extra = "") {
  const std::string cmd = "scripts/make_certs.sh '" + dir.string() + "' " + extra + " > '" +
                          dir.string() + ".log' 2>&1";
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

// A CA + server certificate + token (Certs()), and a second, unrelated set for the wrong-CA and
// wrong-token tests (OtherCerts()).
struct CertSet {
  fs::path dir;
  std::string ca_pem, cert_pem, key_pem, token;
  fs::path ca() const { return dir / "ca.pem"; }
  fs::path cert() const { return dir / "server.pem"; }
  fs::path key() const { return dir / "server.key"; }
  fs::path token_file() const { return dir / "token"; }
};

inline CertSet LoadCertSet(const fs::path& dir) {
  CertSet c;
  c.dir = dir;
  c.ca_pem = Slurp(c.ca());
  c.cert_pem = Slurp(c.cert());
  c.key_pem = Slurp(c.key());
  c.token = Slurp(c.token_file());
  while (!c.token.empty() && (c.token.back() == '\n' || c.token.back() == '\r')) c.token.pop_back();
  return c;
}

// Made once per process, removed at exit.
struct CertHolder {
  CertSet set;
  explicit CertHolder(const std::string& name, const std::string& extra) {
    const fs::path d = TempDir(name);
    const int rc = MakeCerts(d, extra);
    EXPECT_EQ(rc, 0) << Slurp(d.string() + ".log");
    set = LoadCertSet(d);
  }
  ~CertHolder() {
    std::error_code ec;
    fs::remove_all(set.dir, ec);
    fs::remove(set.dir.string() + ".log", ec);
  }
};

inline const CertSet& Certs() {
  static const CertHolder h("certs", "--hosts learner.test");
  return h.set;
}

inline const CertSet& OtherCerts() {
  static const CertHolder h("othercerts", "");
  return h.set;
}

}  // namespace cotrain::testing
