// One rule for the HOST:PORT addresses of every flag (--listen, --learner, --metrics-addr,
// --health-addr): the syntax, checked before anything starts, and the socket address of a host.
#pragma once

#include <netinet/in.h>

#include <string>

#include "common/util/status.h"

namespace cotrain {

struct HostPort {
  std::string host;  // "" (all interfaces), an IPv4 literal, an IPv6 literal (no brackets), a name
  int port = 0;      // 0..65535
  bool v6 = false;   // written [ADDRESS]:PORT
};

// Parses HOST:PORT or [IPV6]:PORT. HOST is empty (all interfaces), an IPv4 literal, a host name
// (RFC 1123 labels; its last label not all digits, so that "1.2.3.4.5" is a bad IPv4 address
// rather than a name) or, in brackets, an IPv6 literal. PORT is 0..65535. InvalidArgument
// "<flag> '<addr>': <why>" otherwise.
Result<HostPort> ParseHostPort(const std::string& addr, const std::string& flag);

// The address of `hp` to bind: a literal as it is, an empty host as 0.0.0.0, a name through
// getaddrinfo (its first IPv4 or IPv6 address). InvalidArgument naming the flag when a name does
// not resolve.
struct SocketAddress {
  bool v6 = false;
  sockaddr_in v4{};
  sockaddr_in6 v6addr{};
};
Result<SocketAddress> ResolveForBind(const HostPort& hp, const std::string& addr,
                                     const std::string& flag);

// True for 127.0.0.0/8, ::1 (also as ::ffff:127.x.y.z), "localhost" (any case) and "unix:" (a
// unix socket): the one loopback rule of the listen policy, the group's own address and the
// actor. `host` as HostPort::host has it (an IPv6 literal without brackets).
bool IsLoopbackHost(const std::string& host);

}  // namespace cotrain
