// Prometheus metrics through Debian's prometheus-cpp 1.0.1 (core + pull): the metric types,
// registry and text exposition are prometheus-cpp's; this file adds what every cotrain process
// needs around them: one HOST:PORT rule for the server (common/util/host_port.h) with one-line
// errors, the process metrics Prometheus's client libraries export (prometheus-cpp 1.0.1 has no
// process collector), counters set from running totals, info metrics, metrics computed at scrape
// time, and the duration buckets of every histogram. The metric reference is docs/metrics.md.
//
// Process-wide effect: a binary that links this file has its pthread_attr_setstacksize raise any
// thread stack size below 512 KiB to 512 KiB (civetweb's compiled-in 100 KiB stacks are smaller
// than the static TLS of a process with LibTorch and OpenBLAS; see metrics_exporter.cc).
#pragma once

#include <prometheus/client_metric.h>
#include <prometheus/collectable.h>
#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/metric_family.h>
#include <prometheus/registry.h>

#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "common/util/status.h"

namespace prometheus {
class Exposer;
}  // namespace prometheus

namespace cotrain {

// The project's version ("0.1.0", CMake's PROJECT_VERSION), the `version` label of the info
// metrics.
const char* CotrainVersion();

// Raises `counter` to `total`, a running total kept by the caller (prometheus-cpp counters only
// count up). A total below the counter's value (or NaN) leaves it as it is: a counter never goes
// back.
void SetCounterTotal(prometheus::Counter& counter, double total);

// Registers the gauge `name` (by convention `..._info`) with one series of value 1 whose labels
// carry the facts (rank, world size, version, ...), the pattern of Prometheus's `*_build_info`.
void AddInfoMetric(prometheus::Registry& registry, const std::string& name, const std::string& help,
                   const std::map<std::string, std::string>& labels);

// Bucket upper bounds of every duration histogram, s: 1 ms to 100 s in 1-2.5-5 steps (+Inf is
// implicit).
const prometheus::Histogram::BucketBoundaries& DurationBucketsSeconds();

// Building scrape-time metric families (for Collect() implementations).
prometheus::MetricFamily& AddFamily(std::vector<prometheus::MetricFamily>* families,
                                    const std::string& name, const std::string& help,
                                    prometheus::MetricType type);
// One sample of a gauge or counter family (the value goes to the field of the family's type).
void AddSample(prometheus::MetricFamily* family, double value,
               const std::map<std::string, std::string>& labels = {});

// Metrics computed on every scrape by `collect`, which appends families to its argument (with
// AddFamily/AddSample). `collect` runs on the server's threads, one scrape at a time; what it reads
// must outlive the MetricsServer it is given to.
class CallbackCollector : public prometheus::Collectable {
 public:
  using Fill = std::function<void(std::vector<prometheus::MetricFamily>*)>;
  explicit CallbackCollector(Fill collect) : collect_(std::move(collect)) {}
  std::vector<prometheus::MetricFamily> Collect() const override;

 private:
  mutable std::mutex mu_;  // one scrape at a time
  Fill collect_;
};

// The standard process metrics of Prometheus's client libraries, read from /proc/self on every
// scrape: process_cpu_seconds_total (user + system CPU time, s; counter),
// process_resident_memory_bytes, process_virtual_memory_bytes, process_start_time_seconds (Unix
// time, s), process_open_fds, process_max_fds and process_threads (gauges). A figure that cannot
// be read is left out.
std::shared_ptr<prometheus::Collectable> MakeProcessCollector();

// The exposition text (format 0.0.4) of `collectables`, in order; for tests and diagnostics.
std::string ExpositionText(
    const std::vector<std::shared_ptr<prometheus::Collectable>>& collectables);

// prometheus-cpp's Exposer (civetweb) serving GET /metrics: plaintext HTTP, no token, two worker
// threads, 200 with "Content-Type: text/plain; charset=utf-8" (gzip when asked for), 404 for
// other paths and methods. The body is every collectable given to Start, the process metrics
// (MakeProcessCollector) and prometheus-cpp's own exposer_* metrics (scrapes served, bytes,
// latency). A request not complete within 5 s is dropped.
class MetricsServer {
 public:
  // Binds HOST:PORT and serves `collectables` (kept alive by the server). The address follows
  // the rule of every address flag (common/util/host_port.h): HOST an IPv4 literal ("0.0.0.0",
  // "127.0.0.1"), a host name ("localhost", resolved here to its IPv4 address) or empty (all
  // interfaces); PORT 0..65535, 0 for a free port (port() says which). Debian's civetweb has no
  // IPv6: a bracketed IPv6 literal is InvalidArgument. Errors are one line naming the address:
  // InvalidArgument for bad address text, a port out of range, a name that does not resolve (to
  // IPv4); Unavailable when the address cannot be bound ("cannot bind to 127.0.0.1:9100: 98
  // (Address already in use)").
  static Result<std::unique_ptr<MetricsServer>> Start(
      const std::string& addr, std::vector<std::shared_ptr<prometheus::Collectable>> collectables);

  MetricsServer(const MetricsServer&) = delete;
  MetricsServer& operator=(const MetricsServer&) = delete;
  // Stops serving: waits for the scrapes in progress and joins the server's threads. Within
  // milliseconds when idle (civetweb's accept loop polls for 2 s at a time: connections to the
  // port wake it); a client in the middle of a request holds it up to 2 s more (civetweb's
  // workers see the stop between their 2 s polls).
  ~MetricsServer();

  // The bound port (the free one picked for port 0).
  int port() const { return port_; }

 private:
  MetricsServer(std::unique_ptr<prometheus::Exposer> exposer, std::string wake_ip, int port,
                std::vector<std::shared_ptr<prometheus::Collectable>> collectables);

  std::unique_ptr<prometheus::Exposer> exposer_;
  std::string wake_ip_;  // where the destructor connects to wake the accept loop
  int port_;
  std::vector<std::shared_ptr<prometheus::Collectable>> collectables_;  // exposer_ holds weak_ptrs
};

// A process's --metrics-addr, started one way in every binary: a new registry holding the info
// metric `info_name` (AddInfoMetric with `labels`), served with `extra` (collectables read at
// scrape time) by a MetricsServer on `addr`; logs the URL. The caller registers its own metrics in
// `registry`, which the server keeps alive. Errors are MetricsServer::Start's, with the message
// prefixed "--metrics-addr: " (InvalidArgument for a bad address: exit 2 at the edge).
struct ProcessMetrics {
  std::shared_ptr<prometheus::Registry> registry;
  std::unique_ptr<MetricsServer> server;
};
Result<ProcessMetrics> ServeProcessMetrics(
    const std::string& addr, const std::string& info_name, const std::string& info_help,
    const std::map<std::string, std::string>& labels,
    std::vector<std::shared_ptr<prometheus::Collectable>> extra = {});

}  // namespace cotrain
