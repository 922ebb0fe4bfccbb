// Prometheus metrics through prometheus-cpp (common/util/metrics_exporter.h): counters set from
// totals, info metrics, scrape-time collectors, the process metrics read from /proc, the text of
// NaN, and MetricsServer over real sockets on 127.0.0.1 (status codes and headers, fresh values
// on every scrape, a silent client, a prompt destructor, no SIGPIPE, address errors, port 0).
#include "common/util/metrics_exporter.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <ctime>
#include <future>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/testing/exposition.h"
#include "tests/testing/process.h"

namespace cotrain {
namespace {

using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

constexpr auto kDeadline = 5s;  // generous bound for anything the tests wait for

double Value(const std::string& text, const std::string& name_and_labels) {
  return testing::SeriesValue(text, name_and_labels);
}

std::shared_ptr<prometheus::Registry> NewRegistry() {
  return std::make_shared<prometheus::Registry>();
}

// ---------------------------------------------------------------------------------------------
// The helpers

TEST(SetCounterTotalTest, RaisesToTheTotalAndNeverGoesBack) {
  auto r = NewRegistry();
  prometheus::Counter& c =
      prometheus::BuildCounter().Name("c_total").Help("h").Register(*r).Add({});
  SetCounterTotal(c, 10);
  EXPECT_EQ(c.Value(), 10);
  SetCounterTotal(c, 25);
  EXPECT_EQ(c.Value(), 25);
  SetCounterTotal(c, 3);  // a lower total: ignored
  EXPECT_EQ(c.Value(), 25);
  SetCounterTotal(c, std::nan(""));
  EXPECT_EQ(c.Value(), 25);
  SetCounterTotal(c, 1e15 + 1);  // exact for whole numbers below 2^53
  EXPECT_EQ(c.Value(), 1e15 + 1);
  const std::string text = ExpositionText({r});
  EXPECT_NE(text.find("# TYPE c_total counter\n"), std::string::npos) << text;
}

TEST(InfoMetricTest, IsAGaugeOfOneWithTheLabels) {
  auto r = NewRegistry();
  AddInfoMetric(*r, "x_info", "About x.", {{"rank", "1"}, {"world_size", "2"}, {"version", "v"}});
  const std::string text = ExpositionText({r});
  EXPECT_NE(text.find("# TYPE x_info gauge\n"), std::string::npos) << text;
  EXPECT_EQ(Value(text, "x_info{rank=\"1\",version=\"v\",world_size=\"2\"}"), 1) << text;
  EXPECT_STRNE(CotrainVersion(), "unknown");
}

// A NaN gauge (the NaN rule of docs/metrics.md) is written as prometheus-cpp 1.0.1 writes it,
// "Nan", which Prometheus's parser (Go's ParseFloat, any case) reads as NaN; the scrape test
// (tests/metrics/test_prometheus_scrape.py) has promtool check it.
TEST(ExpositionTest, NanGaugesAreWrittenAndReadBackAsNan) {
  auto r = NewRegistry();
  prometheus::Gauge& g = prometheus::BuildGauge().Name("g").Help("h").Register(*r).Add({});
  g.Set(3);
  EXPECT_EQ(Value(ExpositionText({r}), "g"), 3);
  g.Set(std::nan(""));
  const std::string text = ExpositionText({r});
  EXPECT_NE(text.find("\ng Nan\n"), std::string::npos) << text;
  EXPECT_TRUE(std::isnan(Value(text, "g")));
}

TEST(CallbackCollectorTest, RunsOnEveryCollect) {
  std::atomic<int> calls{0};
  auto c = std::make_shared<CallbackCollector>([&](std::vector<prometheus::MetricFamily>* out) {
    ++calls;
    AddSample(&AddFamily(out, "seen_total", "Collects.", prometheus::MetricType::Counter),
              calls.load(), {{"k", "v"}});
    AddSample(&AddFamily(out, "now", "A gauge.", prometheus::MetricType::Gauge), -1.5);
  });
  EXPECT_EQ(Value(ExpositionText({c}), "seen_total{k=\"v\"}"), 1);
  const std::string text = ExpositionText({c});
  EXPECT_EQ(Value(text, "seen_total{k=\"v\"}"), 2);
  EXPECT_EQ(Value(text, "now"), -1.5);
  EXPECT_NE(text.find("# TYPE now gauge\n"), std::string::npos) << text;
}

TEST(ProcessCollectorTest, ExportsTheStandardProcessMetricsFromProc) {
  auto p = MakeProcessCollector();
  const std::string before = ExpositionText({p});
  for (const char* name : {"process_cpu_seconds_total", "process_resident_memory_bytes",
                           "process_virtual_memory_bytes", "process_start_time_seconds",
                           "process_open_fds", "process_max_fds", "process_threads"}) {
    EXPECT_FALSE(std::isnan(Value(before, name))) << name << " missing:\n" << before;
  }
  EXPECT_NE(before.find("# TYPE process_cpu_seconds_total counter\n"), std::string::npos);
  EXPECT_GT(Value(before, "process_resident_memory_bytes"), 1e6);
  EXPECT_GE(Value(before, "process_virtual_memory_bytes"),
            Value(before, "process_resident_memory_bytes"));
  const double now = static_cast<double>(std::time(nullptr));
  EXPECT_LE(Value(before, "process_start_time_seconds"), now + 2);
  EXPECT_GT(Value(before, "process_start_time_seconds"), now - 3600);
  EXPECT_GE(Value(before, "process_threads"), 1);

  // Files opened, a thread started and CPU burnt show in the next collection.
  std::vector<int> fds;
  for (int i = 0; i < 5; ++i) fds.push_back(::open("/dev/null", O_RDONLY | O_CLOEXEC));
  std::promise<void> done;
  std::thread t([f = done.get_future()] { f.wait(); });  // alive, idle, until done is set
  const double cpu0 = Value(before, "process_cpu_seconds_total");
  volatile double sink = 0;
  ASSERT_TRUE(testproc::WaitUntil(
      [&] {
        for (int i = 0; i < 1000000; ++i) sink = sink + std::sqrt(static_cast<double>(i));
        return Value(ExpositionText({p}), "process_cpu_seconds_total") >= cpu0 + 0.05;
      },
      30.0));
  const std::string after = ExpositionText({p});
  EXPECT_GE(Value(after, "process_open_fds"), Value(before, "process_open_fds") + 5) << after;
  EXPECT_GE(Value(after, "process_threads"), Value(before, "process_threads") + 1) << after;
  done.set_value();
  t.join();
  for (int fd : fds) ::close(fd);
}

// ---------------------------------------------------------------------------------------------
// The HTTP server, through raw sockets

// A socket connected to 127.0.0.1:port, or -1. `rcvbuf` > 0 sets SO_RCVBUF before connecting.
int Connect(int port, int rcvbuf = 0) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  if (rcvbuf > 0) ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof(rcvbuf));
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<const sockaddr*>(&a), sizeof(a)) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

bool SendRaw(int fd, const std::string& data) {
  size_t sent = 0;
  while (sent < data.size()) {
    const ssize_t n = ::send(fd, data.data() + sent, data.size() - sent, MSG_NOSIGNAL);
    if (n <= 0) return false;
    sent += static_cast<size_t>(n);
  }
  return true;
}

// Reads until the peer closes (or resets) the connection or `timeout` passes; *closed says which.
std::string ReadUntilClosed(int fd, Clock::duration timeout, bool* closed) {
  const auto deadline = Clock::now() + timeout;
  std::string out;
  char buf[65536];
  *closed = false;
  while (true) {
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
    if (left.count() <= 0) return out;
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
    const ssize_t n = ::recv(fd, buf, sizeof(buf), 0);
    if (n <= 0) {
      *closed = true;
      return out;
    }
    out.append(buf, static_cast<size_t>(n));
  }
}

struct HttpResponse {
  std::string raw;
  bool closed = false;  // the server closed the connection within the deadline
  int status = 0;       // 0: no status line
  std::map<std::string, std::string> headers;
  std::string body;

  // The value of header field `name`, empty when absent.
  std::string Header(const std::string& name) const {
    const auto it = headers.find(name);
    return it == headers.end() ? "" : it->second;
  }
};

HttpResponse Parse(std::string raw, bool closed) {
  HttpResponse r;
  r.raw = std::move(raw);
  r.closed = closed;
  const size_t end = r.raw.find("\r\n\r\n");
  if (end == std::string::npos) return r;
  std::vector<std::string> lines;
  std::istringstream in(r.raw.substr(0, end));
  for (std::string line; std::getline(in, line);) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    lines.push_back(line);
  }
  if (lines.empty() || lines[0].rfind("HTTP/1.1 ", 0) != 0) return r;
  r.status = std::atoi(lines[0].c_str() + 9);
  for (size_t i = 1; i < lines.size(); ++i) {
    const size_t colon = lines[i].find(": ");
    if (colon != std::string::npos)
      r.headers[lines[i].substr(0, colon)] = lines[i].substr(colon + 2);
  }
  r.body = r.raw.substr(end + 4);
  return r;
}

// Sends `request` on a new connection and reads the response until the server closes it.
HttpResponse Exchange(int port, const std::string& request, Clock::duration timeout = kDeadline) {
  const int fd = Connect(port);
  if (fd < 0) return {};
  bool closed = false;
  std::string raw;
  if (SendRaw(fd, request)) raw = ReadUntilClosed(fd, timeout, &closed);
  ::close(fd);
  return Parse(std::move(raw), closed);
}

std::string Get(const std::string& path) {
  return "GET " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\nUser-Agent: test\r\n\r\n";
}

class MetricsServerTest : public ::testing::Test {
 protected:
  std::unique_ptr<MetricsServer> StartServer() {
    Result<std::unique_ptr<MetricsServer>> r = MetricsServer::Start("127.0.0.1:0", {registry_});
    EXPECT_TRUE(r.ok()) << r.status().ToString();
    if (!r.ok()) return nullptr;
    EXPECT_GT(r.value()->port(), 0);
    return std::move(r).value();
  }
  prometheus::Gauge& Gauge(const std::string& name, const prometheus::Labels& labels = {}) {
    return prometheus::BuildGauge().Name(name).Help("A gauge.").Register(*registry_).Add(labels);
  }

  std::shared_ptr<prometheus::Registry> registry_ = NewRegistry();
};

TEST_F(MetricsServerTest, ServesTheExpositionWithFreshValuesAndTheProcessMetrics) {
  Gauge("cotrain_up").Set(1);
  prometheus::Counter& steps = prometheus::BuildCounter()
                                   .Name("cotrain_steps_total")
                                   .Help("Steps.")
                                   .Register(*registry_)
                                   .Add({{"actor", "a\"1"}});
  SetCounterTotal(steps, 10);
  auto server = StartServer();
  ASSERT_NE(server, nullptr);

  HttpResponse r = Exchange(server->port(), Get("/metrics"));
  EXPECT_TRUE(r.closed);
  ASSERT_EQ(r.status, 200) << r.raw;
  EXPECT_EQ(r.Header("Content-Type").rfind("text/plain", 0), 0u) << r.raw;
  EXPECT_NE(r.body.find("cotrain_steps_total{actor=\"a\\\"1\"} 10\n"), std::string::npos) << r.body;
  EXPECT_EQ(Value(r.body, "cotrain_up"), 1);
  EXPECT_GT(Value(r.body, "process_resident_memory_bytes"), 0) << r.body;
  EXPECT_GT(Value(r.body, "process_open_fds"), 0) << r.body;

  // The next scrape shows the update and a metric registered since.
  SetCounterTotal(steps, 25);
  Gauge("cotrain_new").Set(-1.25);
  r = Exchange(server->port(), Get("/metrics"));
  ASSERT_EQ(r.status, 200) << r.raw;
  EXPECT_NE(r.body.find("cotrain_steps_total{actor=\"a\\\"1\"} 25\n"), std::string::npos);
  EXPECT_EQ(Value(r.body, "cotrain_new"), -1.25);
  EXPECT_GE(Value(r.body, "exposer_scrapes_total"), 1);

  // A query string is ignored; HTTP/1.0 is served too.
  r = Exchange(server->port(), Get("/metrics?name[]=cotrain_up"));
  EXPECT_EQ(r.status, 200) << r.raw;
  r = Exchange(server->port(), "GET /metrics HTTP/1.0\r\n\r\n");
  EXPECT_EQ(r.status, 200) << r.raw;
  EXPECT_EQ(Value(r.body, "cotrain_new"), -1.25);
}

TEST_F(MetricsServerTest, OtherPathsAndMethodsAre404AndGarbageIsNoHarm) {
  Gauge("x").Set(1);
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  // (civetweb matches a handler's path as a prefix: /metricsx would be served.)
  for (const std::string path : {"/other", "/", "/metric"}) {
    const HttpResponse r = Exchange(server->port(), Get(path));
    EXPECT_EQ(r.status, 404) << path << ": " << r.raw;
    EXPECT_EQ(r.body.find("# TYPE"), std::string::npos);
  }
  const HttpResponse post = Exchange(
      server->port(), "POST /metrics HTTP/1.1\r\nHost: h\r\nContent-Length: 5\r\n\r\nhello");
  EXPECT_EQ(post.status, 404) << post.raw;
  for (const std::string& bad : {std::string("\x00\x01\xff\xfegarbage\r\n\r\n", 15),
                                 std::string("GET metrics\r\n\r\n"), std::string(20 * 1024, 'A')}) {
    Exchange(server->port(), bad, 2s);
  }
  const HttpResponse r = Exchange(server->port(), Get("/metrics"));
  EXPECT_EQ(r.status, 200) << r.raw;
  EXPECT_EQ(Value(r.body, "x"), 1);
}

TEST_F(MetricsServerTest, SilentClientDoesNotStopTheNextOneFromBeingServed) {
  Gauge("x").Set(1);
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  const int silent = Connect(server->port());
  ASSERT_GE(silent, 0);
  const auto start = Clock::now();
  const HttpResponse r = Exchange(server->port(), Get("/metrics"), 3s);
  EXPECT_EQ(r.status, 200) << r.raw;
  EXPECT_LT(Clock::now() - start, 2s) << "the second client waited for the silent one";
  ::close(silent);
}

TEST_F(MetricsServerTest, DestructorIsPromptAfterScrapes) {
  Gauge("x").Set(1);
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  ASSERT_EQ(Exchange(server->port(), Get("/metrics")).status, 200);
  const auto start = Clock::now();
  server.reset();
  EXPECT_LT(Clock::now() - start, 500ms) << "civetweb's accept loop was not woken";
}

TEST_F(MetricsServerTest, DestructorIsBoundedWhileAClientIsMidRequest) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  const int port = server->port();
  const int silent = Connect(port);
  ASSERT_GE(silent, 0);
  ASSERT_TRUE(SendRaw(silent, "GET /metr"));  // half a request: a worker waits for the rest
  // The server accepts in order: once a later connection is answered, the half-sent one has been
  // taken by a worker.
  ASSERT_EQ(Exchange(port, Get("/metrics")).status, 200);
  // A worker reading a request sees the stop between its polls of the socket, civetweb's 2 s
  // quantum: the destructor waits for that, not for the 5 s request timeout.
  const auto start = Clock::now();
  server.reset();
  EXPECT_LT(Clock::now() - start, 4s);
  ::close(silent);
  EXPECT_EQ(Exchange(port, Get("/metrics"), 500ms).status, 0);  // nothing serves any more
}

// A client that resets the connection mid-response puts the server's socket in the state where
// send() raises SIGPIPE unless told not to.
TEST_F(MetricsServerTest, ClientGoneMidResponseDoesNotRaiseSigpipe) {
  const std::string long_value(2000, 'v');
  auto& big = prometheus::BuildGauge().Name("big").Help("").Register(*registry_);
  for (int i = 0; i < 2000; ++i) {  // a ~4 MB body: more than the socket buffers hold
    big.Add({{"i", std::to_string(i)}, {"pad", long_value}}).Set(i);
  }
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  for (int round = 0; round < 3; ++round) {
    const int fd = Connect(server->port(), 4096);
    ASSERT_GE(fd, 0);
    ASSERT_TRUE(SendRaw(fd, Get("/metrics")));
    ::shutdown(fd, SHUT_WR);
    char buf[1024];
    pollfd p{fd, POLLIN, 0};
    ASSERT_EQ(::poll(&p, 1, 5000), 1);
    ASSERT_GT(::recv(fd, buf, sizeof(buf), 0), 0);  // the response has started
    const linger reset{1, 0};
    ::setsockopt(fd, SOL_SOCKET, SO_LINGER, &reset, sizeof(reset));
    ::close(fd);  // RST
  }
  // Still alive (this process too) and serving.
  const HttpResponse r = Exchange(server->port(), Get("/metrics"), 20s);
  ASSERT_EQ(r.status, 200) << r.raw.substr(0, 200);
  EXPECT_GT(r.body.size(), 4'000'000u);
}

TEST(MetricsServerStartTest, BadAddressesAreErrorsNamingThem) {
  auto registry = NewRegistry();
  // The rule of every address flag (common/util/host_port.h); a host name that does not resolve
  // ("no-such-host.invalid", RFC 2606) is bad input too, and so is IPv6 (Debian's civetweb has
  // none).
  for (const std::string addr :
       {"300.1.1.1:80", "1.2.3.4.5:80", "x:y", ":99999", "127.0.0.1", "127.0.0.1:", "127.0.0.1:-1",
        "127.0.0.1:65536", "127.0.0.1:80x", "[::1", "[::1]9100", "[nope]:80", "bad_name!:80",
        "no-such-host.invalid:80", "::1:80", "[::1]:0", "[::]:9100"}) {
    const auto r = MetricsServer::Start(addr, {registry});
    ASSERT_FALSE(r.ok()) << addr;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << addr;
    EXPECT_NE(r.status().message().find("'" + addr + "'"), std::string::npos)
        << addr << ": " << r.status().message();
    EXPECT_EQ(r.status().message().find('\n'), std::string::npos) << r.status().message();
  }
  EXPECT_NE(MetricsServer::Start(":99999", {registry}).status().message().find("[0, 65535]"),
            std::string::npos);
  EXPECT_NE(MetricsServer::Start("[::]:9100", {registry}).status().message().find("IPv6"),
            std::string::npos);
}

TEST(MetricsServerStartTest, PortInUseIsAnErrorNamingTheAddress) {
  auto registry = NewRegistry();
  auto first = MetricsServer::Start("127.0.0.1:0", {registry});
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  const std::string addr = "127.0.0.1:" + std::to_string(first.value()->port());
  const auto second = MetricsServer::Start(addr, {registry});
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), StatusCode::kUnavailable);
  const std::string m = second.status().message();
  EXPECT_NE(m.find("'" + addr + "'"), std::string::npos) << m;
  EXPECT_NE(m.find("cannot bind"), std::string::npos) << m;
  EXPECT_NE(m.find("Address already in use"), std::string::npos) << m;
  EXPECT_EQ(m.find('\n'), std::string::npos) << m;
}

TEST(MetricsServerStartTest, AcceptsLocalhostAndAllInterfaces) {
  auto registry = NewRegistry();
  prometheus::BuildGauge().Name("x").Help("").Register(*registry).Add({}).Set(7);
  // An empty host is all interfaces, as for --listen; "localhost" is a host name like others.
  for (const std::string addr : {"localhost:0", "0.0.0.0:0", ":0"}) {
    auto server = MetricsServer::Start(addr, {registry});
    ASSERT_TRUE(server.ok()) << addr << ": " << server.status().ToString();
    const HttpResponse r = Exchange(server.value()->port(), Get("/metrics"));
    EXPECT_EQ(r.status, 200) << addr;
    EXPECT_EQ(Value(r.body, "x"), 7) << addr;
  }
}

}  // namespace
}  // namespace cotrain
