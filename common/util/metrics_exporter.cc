#include "common/util/metrics_exporter.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <string_view>
#include <system_error>

#include "common/util/check.h"
#include "common/util/host_port.h"

namespace cotrain {
namespace {

constexpr int kListenBacklog = 16;
constexpr size_t kReadChunkBytes = 4096;
// After a response, the unread rest of a request is drained (so close() sends FIN, not a reset
// that could destroy the response in flight) for at most this long and this many bytes.
constexpr std::chrono::milliseconds kDrainTimeout{200};
constexpr size_t kMaxDrainBytes = 64 * 1024;
constexpr const char* kMetricsContentType = "text/plain; version=0.0.4; charset=utf-8";

bool IsMetricName(const std::string& s) {
  if (s.empty()) return false;
  for (size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    const bool alpha = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_' || c == ':';
    const bool digit = c >= '0' && c <= '9';
    if (!alpha && !(digit && i > 0)) return false;
  }
  return true;
}

bool IsLabelName(const std::string& s) {
  if (s.empty()) return false;
  for (size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    const bool alpha = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_';
    const bool digit = c >= '0' && c <= '9';
    if (!alpha && !(digit && i > 0)) return false;
  }
  return true;
}

void AppendEscapedLabelValue(const std::string& v, std::string* out) {
  for (const char c : v) {
    if (c == '\\') {
      *out += "\\\\";
    } else if (c == '"') {
      *out += "\\\"";
    } else if (c == '\n') {
      *out += "\\n";
    } else {
      *out += c;
    }
  }
}

void AppendEscapedHelp(const std::string& v, std::string* out) {
  for (const char c : v) {
    if (c == '\\') {
      *out += "\\\\";
    } else if (c == '\n') {
      *out += "\\n";
    } else {
      *out += c;
    }
  }
}

// `{a="x",b="y"}` with the pairs in the given order; empty for no labels.
std::string LabelsText(const std::vector<const std::pair<std::string, std::string>*>& pairs) {
  if (pairs.empty()) return "";
  std::string out = "{";
  for (size_t i = 0; i < pairs.size(); ++i) {
    if (i > 0) out += ',';
    out += pairs[i]->first;
    out += "=\"";
    AppendEscapedLabelValue(pairs[i]->second, &out);
    out += '"';
  }
  out += '}';
  return out;
}

void AppendValue(double v, std::string* out) {
  if (std::isnan(v)) {
    *out += "NaN";
  } else if (std::isinf(v)) {
    *out += v > 0 ? "+Inf" : "-Inf";
  } else {
    char buf[64];
    const auto r = std::to_chars(buf, buf + sizeof(buf), v);  // shortest round-trip form
    out->append(buf, r.ptr);
  }
}

[[noreturn]] void BadName(const char* what, const std::string& name, const std::string& metric) {
  ::cotrain::internal::CheckFail(__FILE__, __LINE__,
                                 std::string(what) + " \"" + name + "\"" +
                                     (metric.empty() ? "" : " (metric \"" + metric + "\")"));
}

const char* TypeName(bool counter) { return counter ? "counter" : "gauge"; }

// "call: strerror(errno)", errno read first.
std::string Errno(const char* call) {
  const int e = errno;
  return std::string(call) + ": " + std::strerror(e);
}

void CloseFd(int fd) {
  if (fd >= 0) ::close(fd);
}

// The end of the request header: the index just past its first empty line ("\r\n\r\n" or a bare
// "\n\n"), or npos while it is incomplete.
size_t HeaderEnd(const std::string& s) {
  for (size_t i = s.find('\n'); i != std::string::npos; i = s.find('\n', i + 1)) {
    if (i + 1 < s.size() && s[i + 1] == '\n') return i + 2;
    if (i + 2 < s.size() && s[i + 1] == '\r' && s[i + 2] == '\n') return i + 3;
  }
  return std::string::npos;
}

std::string Response(int code, const char* reason, const char* content_type,
                     const std::string& body, const char* extra_header = "") {
  std::string out = "HTTP/1.1 " + std::to_string(code) + " " + reason + "\r\n";
  out += "Content-Type: ";
  out += content_type;
  out += "\r\nContent-Length: " + std::to_string(body.size()) + "\r\n";
  out += extra_header;
  out += "Connection: close\r\n\r\n";
  out += body;
  return out;
}

std::string PlainResponse(int code, const char* reason, const char* extra_header = "") {
  return Response(code, reason, "text/plain; charset=utf-8", std::string(reason) + "\n",
                  extra_header);
}

bool IsTokenChar(char c) { return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z') || c == '-'; }

// The response to a complete request header `header` (request line first).
std::string Respond(const std::string& header, const MetricsRegistry& registry) {
  std::string_view line(header);
  line = line.substr(0, line.find('\n'));
  if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
  // METHOD SP request-target SP HTTP-version, single spaces.
  const size_t sp1 = line.find(' ');
  const size_t sp2 = sp1 == std::string_view::npos ? sp1 : line.find(' ', sp1 + 1);
  if (sp2 == std::string_view::npos || line.find(' ', sp2 + 1) != std::string_view::npos) {
    return PlainResponse(400, "Bad Request");
  }
  const std::string_view method = line.substr(0, sp1);
  const std::string_view target = line.substr(sp1 + 1, sp2 - sp1 - 1);
  const std::string_view version = line.substr(sp2 + 1);
  if (method.empty() || !std::all_of(method.begin(), method.end(), IsTokenChar) || target.empty() ||
      target[0] != '/' || version.substr(0, 7) != "HTTP/1.") {
    return PlainResponse(400, "Bad Request");
  }
  if (method == "HEAD") {  // the same response as to any method but GET, without its body
    std::string r = PlainResponse(405, "Method Not Allowed", "Allow: GET\r\n");
    r.resize(r.find("\r\n\r\n") + 4);
    return r;
  }
  if (method != "GET") return PlainResponse(405, "Method Not Allowed", "Allow: GET\r\n");
  if (target.substr(0, target.find('?')) != "/metrics") return PlainResponse(404, "Not Found");
  return Response(200, "OK", kMetricsContentType, registry.Render());
}

// HOST:PORT by the rule of every address flag (common/util/host_port.h): IPv4, [IPv6], a host
// name (resolved here), or an empty host for all interfaces.
Result<SocketAddress> ParseAddress(const std::string& addr) {
  Result<HostPort> hp = ParseHostPort(addr, "metrics address");
  if (!hp.ok()) return hp.status();
  return ResolveForBind(*hp, addr, "metrics address");
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// MetricsRegistry

void MetricsRegistry::SetGauge(const std::string& name, const std::string& help, double value,
                               const Labels& labels) {
  Set(Type::kGauge, name, help, value, labels);
}

void MetricsRegistry::SetCounter(const std::string& name, const std::string& help, double total,
                                 const Labels& labels) {
  Set(Type::kCounter, name, help, total, labels);
}

void MetricsRegistry::Set(Type type, const std::string& name, const std::string& help, double value,
                          const Labels& labels) {
  // The canonical key of the label set: its pairs sorted by name (names are unique).
  std::vector<const std::pair<std::string, std::string>*> sorted;
  sorted.reserve(labels.size());
  for (const auto& l : labels) {
    if (!IsLabelName(l.first)) BadName("invalid metric label name", l.first, name);
    sorted.push_back(&l);
  }
  std::sort(sorted.begin(), sorted.end(),
            [](const auto* a, const auto* b) { return a->first < b->first; });
  for (size_t i = 1; i < sorted.size(); ++i) {
    if (sorted[i]->first == sorted[i - 1]->first) {
      BadName("repeated metric label name", sorted[i]->first, name);
    }
  }
  std::string key = LabelsText(sorted);

  std::lock_guard<std::mutex> lock(mu_);
  auto it = by_name_.find(name);
  if (it == by_name_.end()) {
    if (!IsMetricName(name)) BadName("invalid metric name", name, "");
    it = by_name_.emplace(name, families_.size()).first;
    Family f;
    f.name = name;
    f.help = help;
    f.type = type;
    families_.push_back(std::move(f));
  }
  Family& f = families_[it->second];
  if (f.type != type) {
    ::cotrain::internal::CheckFail(__FILE__, __LINE__,
                                   "metric \"" + name + "\" is a " +
                                       TypeName(f.type == Type::kCounter) + ", not a " +
                                       TypeName(type == Type::kCounter));
  }
  const auto s = f.by_labels.find(key);
  if (s == f.by_labels.end()) {
    std::vector<const std::pair<std::string, std::string>*> given;
    given.reserve(labels.size());
    for (const auto& l : labels) given.push_back(&l);
    f.by_labels.emplace(std::move(key), f.series.size());
    f.series.push_back({LabelsText(given), value});
    return;
  }
  Series& series = f.series[s->second];
  if (type == Type::kCounter && value < series.value) return;  // totals never go back
  series.value = value;
}

std::string MetricsRegistry::Render() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::string out;
  for (const Family& f : families_) {
    out += "# HELP ";
    out += f.name;
    out += ' ';
    AppendEscapedHelp(f.help, &out);
    out += "\n# TYPE ";
    out += f.name;
    out += ' ';
    out += TypeName(f.type == Type::kCounter);
    out += '\n';
    for (const Series& s : f.series) {
      out += f.name;
      out += s.labels_text;
      out += ' ';
      AppendValue(s.value, &out);
      out += '\n';
    }
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// MetricsHttpServer

Result<std::unique_ptr<MetricsHttpServer>> MetricsHttpServer::Start(
    const std::string& addr, const MetricsRegistry* registry, MetricsHttpServerOptions options) {
  COTRAIN_CHECK(registry != nullptr);
  Result<SocketAddress> parsed = ParseAddress(addr);
  if (!parsed.ok()) return parsed.status();
  const auto fail = [&](const std::string& what) {
    return Unavailable("metrics address '" + addr + "': " + what);
  };

  const int fd =
      ::socket(parsed->v6 ? AF_INET6 : AF_INET, SOCK_STREAM | SOCK_NONBLOCK | SOCK_CLOEXEC, 0);
  if (fd < 0) return fail(Errno("socket"));
  const int one = 1;
  if (::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof(one)) != 0) {
    const Status st = fail(Errno("setsockopt(SO_REUSEADDR)"));
    CloseFd(fd);
    return st;
  }
  const int bound =
      parsed->v6
          ? ::bind(fd, reinterpret_cast<const sockaddr*>(&parsed->v6addr), sizeof(parsed->v6addr))
          : ::bind(fd, reinterpret_cast<const sockaddr*>(&parsed->v4), sizeof(parsed->v4));
  if (bound != 0) {
    const Status st = fail(Errno("bind"));
    CloseFd(fd);
    return st;
  }
  if (::listen(fd, kListenBacklog) != 0) {
    const Status st = fail(Errno("listen"));
    CloseFd(fd);
    return st;
  }
  sockaddr_storage local{};
  socklen_t len = sizeof(local);
  if (::getsockname(fd, reinterpret_cast<sockaddr*>(&local), &len) != 0) {
    const Status st = fail(Errno("getsockname"));
    CloseFd(fd);
    return st;
  }
  const int port =
      ntohs(local.ss_family == AF_INET6 ? reinterpret_cast<const sockaddr_in6*>(&local)->sin6_port
                                        : reinterpret_cast<const sockaddr_in*>(&local)->sin_port);
  int wake[2];
  if (::pipe2(wake, O_CLOEXEC | O_NONBLOCK) != 0) {
    const Status st = fail(Errno("pipe"));
    CloseFd(fd);
    return st;
  }
  std::unique_ptr<MetricsHttpServer> server(
      new MetricsHttpServer(fd, wake[0], wake[1], port, registry, options));
  server->thread_ = std::thread([s = server.get()] { s->Run(); });
  return server;
}

MetricsHttpServer::MetricsHttpServer(int listen_fd, int wake_read_fd, int wake_write_fd, int port,
                                     const MetricsRegistry* registry,
                                     MetricsHttpServerOptions options)
    : listen_fd_(listen_fd),
      wake_read_fd_(wake_read_fd),
      wake_write_fd_(wake_write_fd),
      port_(port),
      registry_(registry),
      options_(options) {}

MetricsHttpServer::~MetricsHttpServer() {
  Stop();
  CloseFd(listen_fd_);
  CloseFd(wake_read_fd_);
  CloseFd(wake_write_fd_);
}

void MetricsHttpServer::Stop() {
  std::lock_guard<std::mutex> lock(stop_mu_);
  if (stopped_) return;
  stopped_ = true;
  const char byte = 1;
  // The pipe stays readable from now on: every later wait of the thread returns kStopped.
  while (::write(wake_write_fd_, &byte, 1) < 0 && errno == EINTR) {
  }
  if (thread_.joinable()) thread_.join();
  // No more connections: refuse them rather than leave them waiting in the backlog.
  ::shutdown(listen_fd_, SHUT_RDWR);
}

MetricsHttpServer::Wait MetricsHttpServer::WaitFor(
    int fd, short events, std::chrono::steady_clock::time_point deadline) const {
  while (true) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
        deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return Wait::kTimeout;
    pollfd fds[2] = {{wake_read_fd_, POLLIN, 0}, {fd, events, 0}};
    // +1 ms: poll rounds down, and the deadline check above decides.
    const int n = ::poll(fds, 2, static_cast<int>(std::min<int64_t>(left.count() + 1, 1000)));
    if (n < 0 && errno != EINTR) return Wait::kTimeout;
    if (n <= 0) continue;
    if (fds[0].revents != 0) return Wait::kStopped;
    if (fds[1].revents != 0) return Wait::kReady;  // also POLLERR/POLLHUP: the next call says
  }
}

bool MetricsHttpServer::SendAll(int fd, const std::string& data,
                                std::chrono::steady_clock::time_point deadline) const {
  size_t sent = 0;
  while (sent < data.size()) {
    const ssize_t n = ::send(fd, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
    if (n > 0) {
      sent += static_cast<size_t>(n);
    } else if (n < 0 && errno == EINTR) {
      continue;
    } else if (n < 0 && (errno == EAGAIN || errno == EWOULDBLOCK)) {
      if (WaitFor(fd, POLLOUT, deadline) != Wait::kReady) return false;
    } else {
      return false;  // EPIPE, ECONNRESET, ...
    }
  }
  return true;
}

void MetricsHttpServer::Run() {
  while (true) {
    pollfd fds[2] = {{wake_read_fd_, POLLIN, 0}, {listen_fd_, POLLIN, 0}};
    const int n = ::poll(fds, 2, 1000);
    if (n < 0 && errno != EINTR) {
      // Not expected (EFAULT, ENOMEM): do not spin.
      ::poll(fds, 1, 100);
    }
    if (n <= 0) continue;
    if (fds[0].revents != 0) return;
    if (fds[1].revents == 0) continue;
    const int fd = ::accept4(listen_fd_, nullptr, nullptr, SOCK_NONBLOCK | SOCK_CLOEXEC);
    if (fd < 0) {
      if (errno != EAGAIN && errno != EWOULDBLOCK && errno != EINTR && errno != ECONNABORTED) {
        ::poll(fds, 1, 100);  // EMFILE and the like: back off instead of spinning
      }
      continue;
    }
    connections_accepted_.fetch_add(1);
    Serve(fd);
    ::close(fd);
  }
}

void MetricsHttpServer::Serve(int fd) {
  const auto header_deadline = std::chrono::steady_clock::now() + options_.header_timeout;
  std::string request;
  char buf[kReadChunkBytes];
  size_t end = std::string::npos;
  while (true) {
    end = HeaderEnd(request);
    if (end != std::string::npos) break;
    if (request.size() > options_.max_header_bytes) break;
    if (WaitFor(fd, POLLIN, header_deadline) != Wait::kReady) return;
    const ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
    if (n == 0) return;  // the peer closed before a whole header
    if (n < 0) {
      if (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK) continue;
      return;
    }
    request.append(buf, static_cast<size_t>(n));
  }
  const std::string response = (end == std::string::npos || end > options_.max_header_bytes)
                                   ? PlainResponse(400, "Bad Request")
                                   : Respond(request.substr(0, end), *registry_);
  if (!SendAll(fd, response, std::chrono::steady_clock::now() + options_.write_timeout)) return;
  // Done writing; read what the client still sends (a body, the rest of an oversize header)
  // until it closes, so that close() does not reset the connection under the response.
  ::shutdown(fd, SHUT_WR);
  const auto drain_deadline = std::chrono::steady_clock::now() + kDrainTimeout;
  size_t drained = 0;
  while (drained < kMaxDrainBytes && WaitFor(fd, POLLIN, drain_deadline) == Wait::kReady) {
    const ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
    if (n == 0) return;
    if (n < 0) {
      if (errno == EINTR || errno == EAGAIN || errno == EWOULDBLOCK) continue;
      return;
    }
    drained += static_cast<size_t>(n);
  }
}

}  // namespace cotrain
