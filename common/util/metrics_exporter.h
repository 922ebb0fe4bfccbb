// Metrics for a Prometheus scraper without a client library: a registry of gauges and counters
// rendered in the text exposition format 0.0.4, and a tiny HTTP/1.1 server that serves it on
// GET /metrics. Standard library and POSIX only.
#pragma once

#include <atomic>
#include <chrono>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <unordered_map>
#include <utility>
#include <vector>

#include "common/util/status.h"

namespace cotrain {

// Metric values set by the owning threads, rendered in the Prometheus text exposition format
// 0.0.4. Thread-safe (one mutex). Names must match [a-zA-Z_:][a-zA-Z0-9_:]* and label names
// [a-zA-Z_][a-zA-Z0-9_]*; a bad name, or a label name repeated within one label set, is a
// programming error: CHECK-fail (common/util/check.h) naming it.
//
// A series is identified by its name and its set of label pairs regardless of their order
// ({a="1",b="2"} and {b="2",a="1"} are the same series); it is rendered with the labels in the
// order of the call that first set it.
class MetricsRegistry {
 public:
  using Labels = std::vector<std::pair<std::string, std::string>>;  // rendered in the given order

  // Sets a gauge. `help` is registered the first time a name is seen (later help text is
  // ignored); the type of a name never changes (a name first used as a counter and then as a
  // gauge is a CHECK failure naming it).
  void SetGauge(const std::string& name, const std::string& help, double value,
                const Labels& labels = {});
  // Sets a counter to `total` (a monotonically non-decreasing total kept by the caller); a
  // decrease is ignored (the previous value stays) — callers pass totals, not increments. A NaN
  // total compares as no decrease and is stored.
  void SetCounter(const std::string& name, const std::string& help, double total,
                  const Labels& labels = {});

  // The whole exposition: per name, "# HELP name help\n# TYPE name gauge|counter\n" then one
  // line per label set "name{a=\"x\",b=\"y\"} value\n" (no braces without labels). Names in
  // first-registration order, label sets in first-set order. Label values are escaped (\\, \",
  // \n) and help is escaped (\\, \n). Values: NaN as "NaN", +-inf as "+Inf"/"-Inf", others in the
  // shortest form that round-trips (std::to_chars). Empty when nothing was set.
  std::string Render() const;

 private:
  enum class Type { kGauge, kCounter };
  struct Series {
    std::string labels_text;  // `{a="x",b="y"}` in first-set order, or empty
    double value = 0.0;
  };
  struct Family {
    std::string name;
    std::string help;
    Type type = Type::kGauge;
    std::vector<Series> series;                         // first-set order
    std::unordered_map<std::string, size_t> by_labels;  // canonical label key -> series index
  };

  void Set(Type type, const std::string& name, const std::string& help, double value,
           const Labels& labels);

  mutable std::mutex mu_;
  std::vector<Family> families_;                     // first-registration order; guarded by mu_
  std::unordered_map<std::string, size_t> by_name_;  // name -> index in families_; guarded by mu_
};

// Options of MetricsHttpServer::Start.
struct MetricsHttpServerOptions {
  // A connection whose request header is not complete this long after it was accepted is
  // closed without a response, so a silent client holds up the next one at most this long.
  std::chrono::milliseconds header_timeout{5000};
  // A response not fully written this long after the header was read is abandoned.
  std::chrono::milliseconds write_timeout{5000};
  // A request header (request line, fields and the blank line) longer than this many bytes is
  // answered with 400.
  size_t max_header_bytes = 8192;
};

// A tiny HTTP/1.1 server on one background thread (POSIX sockets; poll on a wake-up pipe, so
// Stop() is prompt even while a client is connected):
//   GET /metrics          -> 200, Content-Type "text/plain; version=0.0.4; charset=utf-8",
//                            body = registry->Render()
//   GET of any other path -> 404 (a query string is ignored: GET /metrics?x=1 is a scrape)
//   other methods         -> 405 with "Allow: GET" (to HEAD without the body)
//   a malformed request line or a header over max_header_bytes -> 400; no complete header within
//   header_timeout, or the peer closing early -> the connection closed without a response.
// Every response has Content-Length and "Connection: close"; one request per connection, one
// connection at a time (others wait in the listen backlog). A header ends at the first empty line
// ("\r\n\r\n", or a bare "\n\n"). Writes use MSG_NOSIGNAL: a client going away never raises
// SIGPIPE.
class MetricsHttpServer {
 public:
  // Binds HOST:PORT and starts serving `registry` (not owned; must outlive the server, never
  // null). The address follows the rule of every address flag (common/util/host_port.h): HOST an
  // IPv4 literal ("0.0.0.0", "127.0.0.1"), a host name ("localhost", resolved here), empty (all
  // interfaces) or a bracketed IPv6 literal ("[::]:9100"); PORT is 0..65535, 0 for an ephemeral
  // port. Errors name the address: InvalidArgument for bad address text, a port out of range or
  // a name that does not resolve, Unavailable when the socket cannot be created, bound (with
  // strerror) or listened on.
  static Result<std::unique_ptr<MetricsHttpServer>> Start(const std::string& addr,
                                                          const MetricsRegistry* registry,
                                                          MetricsHttpServerOptions options = {});

  MetricsHttpServer(const MetricsHttpServer&) = delete;
  MetricsHttpServer& operator=(const MetricsHttpServer&) = delete;
  // Stops and joins the serving thread (Stop()).
  ~MetricsHttpServer();

  // The bound port (the ephemeral one when started with port 0).
  int port() const { return port_; }
  // Connections accepted so far (served or not); for tests and diagnostics.
  int64_t connections_accepted() const { return connections_accepted_.load(); }
  // Stops serving: wakes the thread (also out of a connection in progress, which is closed) and
  // joins it, then shuts the listening socket down (later connections are refused; the
  // destructor closes it). Idempotent and thread-safe; returns within milliseconds.
  void Stop();

 private:
  enum class Wait { kReady, kTimeout, kStopped };

  MetricsHttpServer(int listen_fd, int wake_read_fd, int wake_write_fd, int port,
                    const MetricsRegistry* registry, MetricsHttpServerOptions options);
  void Run();
  void Serve(int fd);
  // Waits until `fd` has one of `events`, the deadline passes, or Stop() is called.
  Wait WaitFor(int fd, short events, std::chrono::steady_clock::time_point deadline) const;
  // Sends all of `data`; false when the peer went away, the deadline passed or Stop() was called.
  bool SendAll(int fd, const std::string& data,
               std::chrono::steady_clock::time_point deadline) const;

  const int listen_fd_;
  const int wake_read_fd_;   // readable once Stop() was called
  const int wake_write_fd_;  // Stop() writes one byte
  const int port_;
  const MetricsRegistry* const registry_;
  const MetricsHttpServerOptions options_;
  std::atomic<int64_t> connections_accepted_{0};
  std::mutex stop_mu_;    // serializes Stop()
  bool stopped_ = false;  // guarded by stop_mu_
  std::thread thread_;
};

}  // namespace cotrain
