#include "common/util/host_port.h"

#include <arpa/inet.h>
#include <netdb.h>
#include <sys/socket.h>

#include <algorithm>
#include <cctype>
#include <cstring>

namespace cotrain {

namespace {

bool AllDigits(const std::string& s) {
  return !s.empty() &&
         std::all_of(s.begin(), s.end(), [](unsigned char c) { return std::isdigit(c) != 0; });
}

// RFC 1123: dot-separated labels of letters, digits and '-', 1..63 characters, not starting or
// ending with '-'; at most 253 characters.
bool IsHostName(const std::string& host) {
  if (host.empty() || host.size() > 253) return false;
  size_t begin = 0;
  while (true) {
    const size_t dot = std::min(host.find('.', begin), host.size());
    const std::string label = host.substr(begin, dot - begin);
    if (label.empty() || label.size() > 63 || label.front() == '-' || label.back() == '-') {
      return false;
    }
    for (const unsigned char c : label) {
      if (!std::isalnum(c) && c != '-') return false;
    }
    if (dot == host.size()) return true;
    begin = dot + 1;
  }
}

}  // namespace

Result<HostPort> ParseHostPort(const std::string& addr, const std::string& flag) {
  const auto bad = [&](const std::string& why) {
    return InvalidArgument(flag + " '" + addr + "': " + why);
  };
  HostPort hp;
  std::string port;
  if (!addr.empty() && addr[0] == '[') {
    const size_t close = addr.find(']');
    if (close == std::string::npos || close + 1 >= addr.size() || addr[close + 1] != ':') {
      return bad("expected [IPV6]:PORT");
    }
    hp.host = addr.substr(1, close - 1);
    hp.v6 = true;
    port = addr.substr(close + 2);
    in6_addr a{};
    if (inet_pton(AF_INET6, hp.host.c_str(), &a) != 1) {
      return bad("'" + hp.host + "' is not an IPv6 address");
    }
  } else {
    const size_t colon = addr.rfind(':');
    if (colon == std::string::npos) return bad("expected HOST:PORT");
    hp.host = addr.substr(0, colon);
    port = addr.substr(colon + 1);
    if (hp.host.find(':') != std::string::npos) {
      return bad("write an IPv6 address as [ADDRESS]:PORT");
    }
  }
  if (!AllDigits(port) || port.size() > 5 || std::stoi(port) > 65535) {
    return bad("the port must be a number in [0, 65535], not '" + port + "'");
  }
  hp.port = std::stoi(port);
  if (hp.v6 || hp.host.empty()) return hp;
  // The last label all digits: meant as an IPv4 literal ("1.2.3.4.5", "300.1.1.1").
  const size_t last_dot = hp.host.rfind('.');
  const std::string last = last_dot == std::string::npos ? hp.host : hp.host.substr(last_dot + 1);
  if (AllDigits(last) || std::all_of(hp.host.begin(), hp.host.end(),
                                     [](unsigned char c) { return std::isdigit(c) || c == '.'; })) {
    in_addr a{};
    if (inet_pton(AF_INET, hp.host.c_str(), &a) != 1) {
      return bad("'" + hp.host + "' is not an IPv4 address");
    }
    return hp;
  }
  if (!IsHostName(hp.host)) {
    return bad("'" + hp.host + "' is not a host name (letters, digits, '-' and dots)");
  }
  return hp;
}

Result<SocketAddress> ResolveForBind(const HostPort& hp, const std::string& addr,
                                     const std::string& flag) {
  SocketAddress out;
  const uint16_t port = htons(static_cast<uint16_t>(hp.port));
  const std::string host = hp.host.empty() ? "0.0.0.0" : hp.host;
  if (inet_pton(AF_INET, host.c_str(), &out.v4.sin_addr) == 1) {
    out.v4.sin_family = AF_INET;
    out.v4.sin_port = port;
    return out;
  }
  if (inet_pton(AF_INET6, host.c_str(), &out.v6addr.sin6_addr) == 1) {
    out.v6 = true;
    out.v6addr.sin6_family = AF_INET6;
    out.v6addr.sin6_port = port;
    return out;
  }
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  addrinfo* found = nullptr;
  const int rc = getaddrinfo(host.c_str(), nullptr, &hints, &found);
  if (rc != 0 || found == nullptr) {
    return InvalidArgument(flag + " '" + addr + "': host '" + host +
                           "' does not resolve: " + gai_strerror(rc));
  }
  // The first IPv4 address, else the first IPv6 one.
  const addrinfo* pick = found;
  for (const addrinfo* a = found; a != nullptr; a = a->ai_next) {
    if (a->ai_family == AF_INET) {
      pick = a;
      break;
    }
  }
  if (pick->ai_family == AF_INET) {
    std::memcpy(&out.v4, pick->ai_addr, sizeof(out.v4));
    out.v4.sin_port = port;
  } else {
    out.v6 = true;
    std::memcpy(&out.v6addr, pick->ai_addr, sizeof(out.v6addr));
    out.v6addr.sin6_port = port;
  }
  freeaddrinfo(found);
  return out;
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

}  // namespace cotrain
