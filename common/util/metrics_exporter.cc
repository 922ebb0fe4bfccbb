#include "common/util/metrics_exporter.h"

#include <CivetServer.h>
#include <arpa/inet.h>
#include <dlfcn.h>
#include <netinet/in.h>
#include <prometheus/exposer.h>
#include <prometheus/text_serializer.h>
#include <pthread.h>
#include <spdlog/spdlog.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <thread>

#include "common/util/host_port.h"

#ifndef COTRAIN_VERSION
#define COTRAIN_VERSION "unknown"
#endif

// civetweb (Debian's 1.15) creates its threads with a 100 KiB stack, compiled in (no option), and
// glibc refuses a thread stack smaller than the process's static TLS: with LibTorch, OpenBLAS and
// glog loaded that is ~105 KiB, and every pthread_create of civetweb fails with EINVAL ("Cannot
// create threads"). This definition interposes on glibc's for the whole process (the binaries that
// link this file): a stack size asked for below kMinThreadStackBytes is raised to it; larger sizes
// pass unchanged to glibc's.
namespace {
constexpr size_t kMinThreadStackBytes = 512 * 1024;
}  // namespace

extern "C" int pthread_attr_setstacksize(pthread_attr_t* attr, size_t size) noexcept {
  using Fn = int (*)(pthread_attr_t*, size_t);
  static const Fn glibc = reinterpret_cast<Fn>(dlsym(RTLD_NEXT, "pthread_attr_setstacksize"));
  return glibc(attr, std::max(size, kMinThreadStackBytes));
}

namespace cotrain {
namespace {

// civetweb says why it could not start only through its log callback: while a server starts
// (serialised by g_start_mu), its messages are collected here; at other times they are dropped
// (civetweb's default: no error log file, nothing printed).
std::mutex g_start_mu;
std::mutex g_sink_mu;
std::string* g_sink = nullptr;  // guarded by g_sink_mu

int LogMessage(const mg_connection* /*conn*/, const char* message) {
  std::lock_guard<std::mutex> lock(g_sink_mu);
  if (g_sink != nullptr && message != nullptr) {
    if (!g_sink->empty()) *g_sink += "; ";
    *g_sink += message;
  }
  return 1;  // handled: civetweb writes nothing itself
}

// The most telling line of civetweb's start-up messages ("cannot bind to ...: 98 (Address
// already in use)"), or all of them.
std::string StartError(const std::string& messages, const std::string& fallback) {
  const size_t bind = messages.find("cannot bind");
  if (bind != std::string::npos) return messages.substr(bind, messages.find("; ", bind) - bind);
  return messages.empty() ? fallback : messages;
}

std::string ReadFile(const char* path) {
  std::ifstream in(path);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// /proc/self/stat fields after the command name (which may contain spaces and parentheses):
// field 3 (state) is fields[0].
std::vector<std::string> StatFields() {
  const std::string stat = ReadFile("/proc/self/stat");
  const size_t paren = stat.rfind(')');
  std::vector<std::string> out;
  if (paren == std::string::npos) return out;
  std::istringstream in(stat.substr(paren + 1));
  for (std::string f; in >> f;) out.push_back(f);
  return out;
}

// Boot time from /proc/stat ("btime SECONDS"), or -1.
double BootTimeSeconds() {
  std::istringstream in(ReadFile("/proc/stat"));
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("btime ", 0) == 0) return std::stod(line.substr(6));
  }
  return -1;
}

class ProcessCollector : public prometheus::Collectable {
 public:
  std::vector<prometheus::MetricFamily> Collect() const override {
    using prometheus::MetricType;
    std::vector<prometheus::MetricFamily> out;
    const std::vector<std::string> f = StatFields();
    const double ticks = static_cast<double>(sysconf(_SC_CLK_TCK));
    const double page = static_cast<double>(sysconf(_SC_PAGESIZE));
    // proc(5) numbering: utime 14, stime 15, num_threads 20, starttime 22, vsize 23, rss 24;
    // field k is f[k - 3].
    const auto field = [&](int k) { return std::stod(f[static_cast<size_t>(k - 3)]); };
    if (f.size() >= 22 && ticks > 0) {
      AddSample(&AddFamily(&out, "process_cpu_seconds_total",
                           "Total user and system CPU time spent in seconds.", MetricType::Counter),
                (field(14) + field(15)) / ticks);
      AddSample(&AddFamily(&out, "process_resident_memory_bytes", "Resident memory size in bytes.",
                           MetricType::Gauge),
                field(24) * page);
      AddSample(&AddFamily(&out, "process_virtual_memory_bytes", "Virtual memory size in bytes.",
                           MetricType::Gauge),
                field(23));
      if (const double boot = BootTimeSeconds(); boot > 0) {
        AddSample(
            &AddFamily(&out, "process_start_time_seconds",
                       "Start time of the process since unix epoch in seconds.", MetricType::Gauge),
            boot + field(22) / ticks);
      }
      AddSample(&AddFamily(&out, "process_threads", "Number of OS threads in the process.",
                           MetricType::Gauge),
                field(20));
    }
    std::error_code ec;
    double fds = 0;
    for (std::filesystem::directory_iterator it("/proc/self/fd", ec), end; !ec && it != end;
         it.increment(ec)) {
      ++fds;
    }
    if (!ec) {
      AddSample(&AddFamily(&out, "process_open_fds", "Number of open file descriptors.",
                           MetricType::Gauge),
                fds);
    }
    rlimit lim{};
    if (getrlimit(RLIMIT_NOFILE, &lim) == 0 && lim.rlim_cur != RLIM_INFINITY) {
      AddSample(&AddFamily(&out, "process_max_fds", "Maximum number of open file descriptors.",
                           MetricType::Gauge),
                static_cast<double>(lim.rlim_cur));
    }
    return out;
  }
};

}  // namespace

const char* CotrainVersion() { return COTRAIN_VERSION; }

void SetCounterTotal(prometheus::Counter& counter, double total) {
  const double now = counter.Value();
  if (total > now) counter.Increment(total - now);  // false for NaN
}

void AddInfoMetric(prometheus::Registry& registry, const std::string& name, const std::string& help,
                   const std::map<std::string, std::string>& labels) {
  prometheus::BuildGauge().Name(name).Help(help).Register(registry).Add(labels).Set(1);
}

const prometheus::Histogram::BucketBoundaries& DurationBucketsSeconds() {
  static const prometheus::Histogram::BucketBoundaries b = {
      0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10, 25, 50, 100};
  return b;
}

prometheus::MetricFamily& AddFamily(std::vector<prometheus::MetricFamily>* families,
                                    const std::string& name, const std::string& help,
                                    prometheus::MetricType type) {
  prometheus::MetricFamily f;
  f.name = name;
  f.help = help;
  f.type = type;
  families->push_back(std::move(f));
  return families->back();
}

void AddSample(prometheus::MetricFamily* family, double value,
               const std::map<std::string, std::string>& labels) {
  prometheus::ClientMetric m;
  for (const auto& [k, v] : labels) m.label.push_back({k, v});
  switch (family->type) {
    case prometheus::MetricType::Counter:
      m.counter.value = value;
      break;
    case prometheus::MetricType::Gauge:
      m.gauge.value = value;
      break;
    default:
      m.untyped.value = value;
      break;
  }
  family->metric.push_back(std::move(m));
}

std::vector<prometheus::MetricFamily> CallbackCollector::Collect() const {
  std::lock_guard<std::mutex> lock(mu_);
  std::vector<prometheus::MetricFamily> out;
  collect_(&out);
  return out;
}

std::shared_ptr<prometheus::Collectable> MakeProcessCollector() {
  return std::make_shared<ProcessCollector>();
}

std::string ExpositionText(
    const std::vector<std::shared_ptr<prometheus::Collectable>>& collectables) {
  std::vector<prometheus::MetricFamily> all;
  for (const auto& c : collectables) {
    std::vector<prometheus::MetricFamily> f = c->Collect();
    all.insert(all.end(), std::make_move_iterator(f.begin()), std::make_move_iterator(f.end()));
  }
  return prometheus::TextSerializer().Serialize(all);
}

Result<std::unique_ptr<MetricsServer>> MetricsServer::Start(
    const std::string& addr, std::vector<std::shared_ptr<prometheus::Collectable>> collectables) {
  const std::string what = "metrics address";
  Result<HostPort> hp = ParseHostPort(addr, what);
  if (!hp.ok()) return hp.status();
  if (hp->v6) {
    return InvalidArgument(what + " '" + addr +
                           "': IPv6 is not supported (Debian's civetweb is built without it); "
                           "give an IPv4 address or a host name");
  }
  Result<SocketAddress> sa = ResolveForBind(*hp, addr, what);
  if (!sa.ok()) return sa.status();
  if (sa->v6) {
    return InvalidArgument(what + " '" + addr + "': host '" + hp->host +
                           "' has no IPv4 address (the metrics server has no IPv6)");
  }
  char ip[INET_ADDRSTRLEN] = {0};
  inet_ntop(AF_INET, &sa->v4.sin_addr, ip, sizeof(ip));
  const std::string listen = std::string(ip) + ":" + std::to_string(hp->port);

  CivetCallbacks callbacks;
  callbacks.log_message = LogMessage;
  std::unique_ptr<prometheus::Exposer> exposer;
  std::string messages;
  {
    std::lock_guard<std::mutex> start(g_start_mu);
    {
      std::lock_guard<std::mutex> lock(g_sink_mu);
      g_sink = &messages;
    }
    std::string failure;
    try {
      exposer = std::make_unique<prometheus::Exposer>(
          std::vector<std::string>{"listening_ports", listen, "num_threads", "2",
                                   "request_timeout_ms", "5000"},
          &callbacks);
    } catch (const std::exception& e) {
      failure = e.what();
    }
    std::lock_guard<std::mutex> lock(g_sink_mu);
    g_sink = nullptr;
    if (!exposer) {
      return Unavailable(what + " '" + addr + "': " + StartError(messages, failure));
    }
  }
  const std::vector<int> ports = exposer->GetListeningPorts();
  if (ports.empty()) return Unavailable(what + " '" + addr + "': no listening port");
  collectables.push_back(MakeProcessCollector());
  for (const auto& c : collectables) exposer->RegisterCollectable(c);
  const std::string wake_ip = sa->v4.sin_addr.s_addr == htonl(INADDR_ANY) ? "127.0.0.1" : ip;
  return std::unique_ptr<MetricsServer>(
      new MetricsServer(std::move(exposer), wake_ip, ports[0], std::move(collectables)));
}

MetricsServer::MetricsServer(std::unique_ptr<prometheus::Exposer> exposer, std::string wake_ip,
                             int port,
                             std::vector<std::shared_ptr<prometheus::Collectable>> collectables)
    : exposer_(std::move(exposer)),
      wake_ip_(std::move(wake_ip)),
      port_(port),
      collectables_(std::move(collectables)) {}

MetricsServer::~MetricsServer() {
  // civetweb's master thread sees its stop flag only between polls of the listening socket, which
  // wait up to 2 s: while the Exposer stops, connections to the port end each poll at once.
  std::atomic<bool> stopped{false};
  std::thread waker([&] {
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<uint16_t>(port_));
    inet_pton(AF_INET, wake_ip_.c_str(), &a.sin_addr);
    while (!stopped.load()) {
      const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
      if (fd >= 0) {
        ::connect(fd, reinterpret_cast<const sockaddr*>(&a), sizeof(a));
        ::close(fd);
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
  });
  exposer_.reset();
  stopped = true;
  waker.join();
}

Result<ProcessMetrics> ServeProcessMetrics(
    const std::string& addr, const std::string& info_name, const std::string& info_help,
    const std::map<std::string, std::string>& labels,
    std::vector<std::shared_ptr<prometheus::Collectable>> extra) {
  ProcessMetrics m;
  m.registry = std::make_shared<prometheus::Registry>();
  AddInfoMetric(*m.registry, info_name, info_help, labels);
  extra.insert(extra.begin(), m.registry);
  Result<std::unique_ptr<MetricsServer>> server = MetricsServer::Start(addr, std::move(extra));
  if (!server.ok()) {
    return Status(server.status().code(), "--metrics-addr: " + server.status().message());
  }
  m.server = std::move(*server);
  spdlog::info("Prometheus metrics (plaintext, no token) on http://{}/metrics (port {})", addr,
               m.server->port());
  return m;
}

}  // namespace cotrain
