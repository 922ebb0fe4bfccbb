// The Prometheus text exposition: MetricsRegistry's rendering (golden text, escaping, special
// values, counters that never go back, name checks), its thread safety, and MetricsHttpServer over
// real sockets on 127.0.0.1 (status codes and headers, fresh values on every scrape, garbage and
// oversize requests, silent clients, a prompt Stop(), no SIGPIPE, address errors).
#include "common/util/metrics_exporter.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <atomic>
#include <cfloat>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "tests/testing/process.h"

namespace cotrain {
namespace {

using Clock = std::chrono::steady_clock;
using namespace std::chrono_literals;

constexpr auto kDeadline = 5s;  // generous bound for anything the tests wait for

std::vector<std::string> Lines(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) out.push_back(line);
  return out;
}

// ---------------------------------------------------------------------------------------------
// Rendering

TEST(MetricsRegistryTest, EmptyRegistryRendersNothing) {
  MetricsRegistry r;
  EXPECT_EQ(r.Render(), "");
}

TEST(MetricsRegistryTest, RendersGaugesAndCountersInFirstRegistrationOrder) {
  MetricsRegistry r;
  r.SetGauge("cotrain_queue_depth", "Fragments waiting for the learner.", 3);
  r.SetCounter("cotrain_env_steps_total", "Environment steps.", 100, {{"actor", "a1"}});
  r.SetCounter("cotrain_env_steps_total", "this later help is ignored", 250, {{"actor", "a2"}});
  r.SetGauge("cotrain_queue_depth", "", 4.5);  // an update keeps the series' place
  r.SetGauge("cotrain_lr", "Learning rate.", 3e-4, {{"group", "main"}, {"kind", "adam"}});
  r.SetCounter("cotrain_env_steps_total", "", 300, {{"actor", "a1"}});
  EXPECT_EQ(r.Render(),
            "# HELP cotrain_queue_depth Fragments waiting for the learner.\n"
            "# TYPE cotrain_queue_depth gauge\n"
            "cotrain_queue_depth 4.5\n"
            "# HELP cotrain_env_steps_total Environment steps.\n"
            "# TYPE cotrain_env_steps_total counter\n"
            "cotrain_env_steps_total{actor=\"a1\"} 300\n"
            "cotrain_env_steps_total{actor=\"a2\"} 250\n"
            "# HELP cotrain_lr Learning rate.\n"
            "# TYPE cotrain_lr gauge\n"
            "cotrain_lr{group=\"main\",kind=\"adam\"} 3e-04\n");
}

TEST(MetricsRegistryTest, LabelsRenderInTheGivenOrderAndIdentifyASeriesAsASet) {
  MetricsRegistry r;
  r.SetGauge("g", "h", 1, {{"z", "1"}, {"a", "2"}});
  r.SetGauge("g", "h", 2, {{"a", "2"}, {"z", "1"}});  // the same series
  r.SetGauge("g", "h", 3, {{"a", "2"}});              // another one
  r.SetGauge("g", "h", 4);                            // and the one without labels
  EXPECT_EQ(r.Render(),
            "# HELP g h\n"
            "# TYPE g gauge\n"
            "g{z=\"1\",a=\"2\"} 2\n"
            "g{a=\"2\"} 3\n"
            "g 4\n");
}

TEST(MetricsRegistryTest, EscapesLabelValuesAndHelp) {
  MetricsRegistry r;
  r.SetGauge("m", "Line one\nline two with \\ and \"quotes\"", 1,
             {{"path", "C:\\tmp\\\"x\"\nnext"}, {"plain", "a b{c}=d,e"}});
  EXPECT_EQ(r.Render(),
            "# HELP m Line one\\nline two with \\\\ and \"quotes\"\n"
            "# TYPE m gauge\n"
            "m{path=\"C:\\\\tmp\\\\\\\"x\\\"\\nnext\",plain=\"a b{c}=d,e\"} 1\n");
}

TEST(MetricsRegistryTest, RendersSpecialValuesAndRoundTripsOthers) {
  MetricsRegistry r;
  r.SetGauge("nan", "", std::numeric_limits<double>::quiet_NaN());
  r.SetGauge("pinf", "", std::numeric_limits<double>::infinity());
  r.SetGauge("ninf", "", -std::numeric_limits<double>::infinity());
  r.SetGauge("big", "", 1e20);
  r.SetGauge("neg", "", -2.5);
  r.SetGauge("int", "", 123456789);
  EXPECT_EQ(r.Render(),
            "# HELP nan \n# TYPE nan gauge\nnan NaN\n"
            "# HELP pinf \n# TYPE pinf gauge\npinf +Inf\n"
            "# HELP ninf \n# TYPE ninf gauge\nninf -Inf\n"
            "# HELP big \n# TYPE big gauge\nbig 1e+20\n"
            "# HELP neg \n# TYPE neg gauge\nneg -2.5\n"
            "# HELP int \n# TYPE int gauge\nint 123456789\n");

  const std::vector<double> values = {
      0.1 + 0.2,     1.0 / 3.0,          1e-300,          DBL_MAX, DBL_MIN,
      -DBL_TRUE_MIN, 12345.678901234567, 2.0 / 3.0 * 1e10};
  MetricsRegistry q;
  for (size_t i = 0; i < values.size(); ++i) {
    q.SetGauge("v", "", values[i], {{"i", std::to_string(i)}});
  }
  const std::vector<std::string> lines = Lines(q.Render());
  ASSERT_EQ(lines.size(), values.size() + 2);
  for (size_t i = 0; i < values.size(); ++i) {
    const std::string& line = lines[i + 2];
    const std::string text = line.substr(line.rfind(' ') + 1);
    EXPECT_EQ(std::strtod(text.c_str(), nullptr), values[i]) << line;
  }
}

TEST(MetricsRegistryTest, CounterDecreaseIsIgnored) {
  MetricsRegistry r;
  r.SetCounter("c_total", "Total.", 10);
  r.SetCounter("c_total", "Total.", 7);  // a decrease: ignored
  EXPECT_EQ(r.Render(), "# HELP c_total Total.\n# TYPE c_total counter\nc_total 10\n");
  r.SetCounter("c_total", "Total.", 10);
  r.SetCounter("c_total", "Total.", 12.5);
  EXPECT_EQ(r.Render(), "# HELP c_total Total.\n# TYPE c_total counter\nc_total 12.5\n");
  // A gauge goes wherever it is set.
  r.SetGauge("g", "", 10);
  r.SetGauge("g", "", -7);
  EXPECT_NE(r.Render().find("\ng -7\n"), std::string::npos);
}

TEST(MetricsRegistryTest, OutputParsesAsTheTextFormat) {
  MetricsRegistry r;
  r.SetGauge("a:b_c", "With \\ and\nnewline.", 1.5, {{"x", "q\"uo\\te\nnl"}, {"_y2", ""}});
  r.SetCounter("requests_total", "", 3, {{"code", "200"}});
  r.SetCounter("requests_total", "", 1, {{"code", "404"}});
  r.SetGauge("temp", "T.", std::numeric_limits<double>::quiet_NaN());
  r.SetGauge("inf", "I.", -std::numeric_limits<double>::infinity());
  r.SetGauge("tiny", "", 1e-300);
  const std::string text = r.Render();
  ASSERT_FALSE(text.empty());
  EXPECT_EQ(text.back(), '\n');

  const std::string name = "[a-zA-Z_:][a-zA-Z0-9_:]*";
  const std::string label = "[a-zA-Z_][a-zA-Z0-9_]*=\"(?:[^\"\\\\\\n]|\\\\[\\\\\"n])*\"";
  const std::regex sample("^(" + name + ")(\\{" + label + "(?:," + label + ")*\\})? (\\S+)$");
  const std::regex help("^# HELP (" + name + ") (?:[^\\\\\\n]|\\\\[\\\\n])*$");
  const std::regex type("^# TYPE (" + name + ") (counter|gauge)$");
  std::map<std::string, std::string> types;
  int samples = 0;
  for (const std::string& line : Lines(text)) {
    std::smatch m;
    if (std::regex_match(line, m, help)) continue;
    if (std::regex_match(line, m, type)) {
      EXPECT_TRUE(types.emplace(m[1], m[2]).second) << "second TYPE line: " << line;
      continue;
    }
    ASSERT_TRUE(std::regex_match(line, m, sample)) << "not a sample line: " << line;
    EXPECT_EQ(types.count(m[1]), 1u) << "sample before its TYPE line: " << line;
    const std::string value = m[3];
    char* end = nullptr;
    std::strtod(value.c_str(), &end);
    EXPECT_EQ(*end, '\0') << "value does not parse: " << line;
    ++samples;
  }
  EXPECT_EQ(samples, 6);
  EXPECT_EQ(types["requests_total"], "counter");
  EXPECT_EQ(types["temp"], "gauge");
}

TEST(MetricsRegistryDeathTest, BadNamesAndTypeChangesAreCheckFailuresNamingThem) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  MetricsRegistry r;
  EXPECT_DEATH(r.SetGauge("bad-name", "", 1), "invalid metric name \"bad-name\"");
  EXPECT_DEATH(r.SetGauge("9lives", "", 1), "invalid metric name \"9lives\"");
  EXPECT_DEATH(r.SetGauge("", "", 1), "invalid metric name \"\"");
  EXPECT_DEATH(r.SetGauge("ok", "", 1, {{"a:b", "x"}}), "invalid metric label name \"a:b\"");
  EXPECT_DEATH(r.SetGauge("ok", "", 1, {{"0a", "x"}}), "invalid metric label name \"0a\"");
  EXPECT_DEATH(r.SetCounter("ok", "", 1, {{"a", "x"}, {"a", "y"}}),
               "repeated metric label name \"a\"");
  r.SetCounter("jobs_total", "", 1);
  EXPECT_DEATH(r.SetGauge("jobs_total", "", 1), "metric \"jobs_total\" is a counter, not a gauge");
  r.SetGauge("depth", "", 1);
  EXPECT_DEATH(r.SetCounter("depth", "", 1), "metric \"depth\" is a gauge, not a counter");
  // The good ones still work.
  r.SetGauge("a:b_c9", "", 2, {{"_l9", "v"}});
  EXPECT_NE(r.Render().find("a:b_c9{_l9=\"v\"} 2\n"), std::string::npos);
}

// ---------------------------------------------------------------------------------------------
// Concurrency

TEST(MetricsRegistryTest, ConcurrentSettersAndRenderer) {
  constexpr int kWriters = 4;
  constexpr int kSteps = 3000;
  MetricsRegistry r;
  std::atomic<int> writers_done{0};
  std::atomic<int> renders{0};
  std::atomic<bool> saw_decrease{false};
  std::thread renderer([&] {
    std::map<std::string, double> last;  // counter series -> last rendered value
    while (writers_done.load() < kWriters || renders.load() == 0) {
      for (const std::string& line : Lines(r.Render())) {
        if (line.rfind("c_total{", 0) != 0) continue;
        const size_t sp = line.rfind(' ');
        const double v = std::strtod(line.c_str() + sp + 1, nullptr);
        const std::string series = line.substr(0, sp);
        if (last.count(series) && v < last[series]) saw_decrease = true;
        last[series] = v;
      }
      ++renders;
    }
  });
  std::vector<std::thread> writers;
  for (int w = 0; w < kWriters; ++w) {
    writers.emplace_back([&, w] {
      const MetricsRegistry::Labels labels = {{"writer", std::to_string(w)}};
      for (int i = 1; i <= kSteps; ++i) {
        r.SetCounter("c_total", "A counter.", i, labels);
        r.SetCounter("c_total", "A counter.", i - 1, labels);  // ignored
        r.SetGauge("g", "A gauge.", i * 0.5, labels);
        r.SetGauge("shared", "One series for all writers.", w);
      }
      ++writers_done;
    });
  }
  for (auto& t : writers) t.join();
  renderer.join();
  EXPECT_GT(renders.load(), 0);
  EXPECT_FALSE(saw_decrease.load()) << "a counter went back between renders";
  const std::string text = r.Render();
  for (int w = 0; w < kWriters; ++w) {
    const std::string l = "{writer=\"" + std::to_string(w) + "\"} ";
    EXPECT_NE(text.find("\nc_total" + l + std::to_string(kSteps) + "\n"), std::string::npos)
        << text;
    EXPECT_NE(text.find("\ng" + l + std::to_string(kSteps / 2) + "\n"), std::string::npos) << text;
  }
  // Exactly one HELP/TYPE pair per name, one line per series: 3 names, 2 * kWriters + 1 series.
  EXPECT_EQ(Lines(text).size(), 3u * 2 + 2 * kWriters + 1);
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

class MetricsHttpServerTest : public ::testing::Test {
 protected:
  std::unique_ptr<MetricsHttpServer> StartServer(MetricsHttpServerOptions options = {}) {
    Result<std::unique_ptr<MetricsHttpServer>> r =
        MetricsHttpServer::Start("127.0.0.1:0", &registry_, options);
    EXPECT_TRUE(r.ok()) << r.status().ToString();
    if (!r.ok()) return nullptr;
    EXPECT_GT(r.value()->port(), 0);
    return std::move(r).value();
  }

  MetricsRegistry registry_;
};

TEST_F(MetricsHttpServerTest, ServesTheExpositionWithHeadersAndFreshValues) {
  registry_.SetGauge("cotrain_up", "1 while the process runs.", 1);
  registry_.SetCounter("cotrain_steps_total", "Steps.", 10, {{"actor", "a\"1"}});
  auto server = StartServer();
  ASSERT_NE(server, nullptr);

  HttpResponse r = Exchange(server->port(), Get("/metrics"));
  EXPECT_TRUE(r.closed);
  ASSERT_EQ(r.status, 200) << r.raw;
  EXPECT_EQ(r.raw.rfind("HTTP/1.1 200 OK\r\n", 0), 0u);
  EXPECT_EQ(r.Header("Content-Type"), "text/plain; version=0.0.4; charset=utf-8");
  EXPECT_EQ(r.Header("Content-Length"), std::to_string(r.body.size()));
  EXPECT_EQ(r.Header("Connection"), "close");
  EXPECT_EQ(r.body, registry_.Render());
  EXPECT_NE(r.body.find("cotrain_steps_total{actor=\"a\\\"1\"} 10\n"), std::string::npos);

  // The next scrape shows the update.
  registry_.SetCounter("cotrain_steps_total", "Steps.", 25, {{"actor", "a\"1"}});
  registry_.SetGauge("cotrain_new", "Registered after the first scrape.", -1.25);
  r = Exchange(server->port(), Get("/metrics"));
  ASSERT_EQ(r.status, 200) << r.raw;
  EXPECT_EQ(r.body, registry_.Render());
  EXPECT_NE(r.body.find("cotrain_steps_total{actor=\"a\\\"1\"} 25\n"), std::string::npos);
  EXPECT_NE(r.body.find("cotrain_new -1.25\n"), std::string::npos);

  // A query string is ignored; HTTP/1.0 and bare LF line ends are served too.
  r = Exchange(server->port(), Get("/metrics?name[]=cotrain_up"));
  EXPECT_EQ(r.status, 200) << r.raw;
  r = Exchange(server->port(), "GET /metrics HTTP/1.0\n\n");
  EXPECT_EQ(r.status, 200) << r.raw;
  EXPECT_EQ(r.body, registry_.Render());
  EXPECT_EQ(server->connections_accepted(), 4);
}

TEST_F(MetricsHttpServerTest, OtherPathsAre404AndOtherMethods405) {
  registry_.SetGauge("x", "", 1);
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  for (const std::string path : {"/other", "/", "/metricsx", "/metrics/"}) {
    const HttpResponse r = Exchange(server->port(), Get(path));
    EXPECT_EQ(r.status, 404) << path << ": " << r.raw;
    EXPECT_EQ(r.Header("Content-Length"), std::to_string(r.body.size()));
    EXPECT_EQ(r.Header("Connection"), "close");
    EXPECT_EQ(r.body.find("# TYPE"), std::string::npos);
  }
  HttpResponse r = Exchange(server->port(),
                            "POST /metrics HTTP/1.1\r\nHost: h\r\nContent-Length: 5\r\n\r\nhello");
  EXPECT_EQ(r.status, 405) << r.raw;
  EXPECT_EQ(r.Header("Allow"), "GET");
  EXPECT_EQ(r.Header("Content-Length"), std::to_string(r.body.size()));
  r = Exchange(server->port(), "DELETE /other HTTP/1.1\r\n\r\n");
  EXPECT_EQ(r.status, 405) << r.raw;
  r = Exchange(server->port(), "HEAD /metrics HTTP/1.1\r\n\r\n");
  EXPECT_EQ(r.status, 405) << r.raw;
  EXPECT_EQ(r.body, "");  // no body after a HEAD
  EXPECT_EQ(Exchange(server->port(), Get("/metrics")).status, 200);
}

TEST_F(MetricsHttpServerTest, GarbageAndOversizeRequestsDoNotStopTheServer) {
  registry_.SetGauge("x", "", 1);
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  const int port = server->port();
  for (const std::string& bad :
       {std::string("\x00\x01\xff\xfegarbage\r\n\r\n", 15), std::string("GET /metrics\r\n\r\n"),
        std::string("GET metrics HTTP/1.1\r\n\r\n"), std::string("GET  /metrics HTTP/1.1\r\n\r\n"),
        std::string("GET /metrics SPDY/3\r\n\r\n"), std::string("\r\n\r\n"),
        std::string("G(T /metrics HTTP/1.1\r\n\r\n")}) {
    const HttpResponse r = Exchange(port, bad);
    EXPECT_EQ(r.status, 400) << "request " << ::testing::PrintToString(bad) << ": " << r.raw;
    EXPECT_TRUE(r.closed);
  }
  // An oversize header (no end in 20 KiB): 400, or at least closed.
  {
    const HttpResponse r = Exchange(port, std::string(20 * 1024, 'A'));
    EXPECT_TRUE(r.closed);
    EXPECT_TRUE(r.status == 400 || r.raw.empty()) << r.raw.substr(0, 200);
  }
  // Header fields past the limit, behind a good request line.
  {
    const std::string big =
        "GET /metrics HTTP/1.1\r\nX-Pad: " + std::string(9000, 'p') + "\r\n\r\n";
    const HttpResponse r = Exchange(port, big);
    EXPECT_TRUE(r.status == 400 || r.raw.empty()) << r.raw.substr(0, 200);
  }
  // Half a header and gone; connected and gone at once.
  {
    const int fd = Connect(port);
    ASSERT_GE(fd, 0);
    ASSERT_TRUE(SendRaw(fd, "GET /metr"));
    ::close(fd);
    const int fd2 = Connect(port);
    ASSERT_GE(fd2, 0);
    ::close(fd2);
  }
  const HttpResponse r = Exchange(port, Get("/metrics"));
  EXPECT_EQ(r.status, 200) << r.raw;
  EXPECT_EQ(r.body, registry_.Render());
}

TEST_F(MetricsHttpServerTest, SilentClientDoesNotStopTheNextOneFromBeingServed) {
  registry_.SetGauge("x", "", 1);
  MetricsHttpServerOptions options;
  options.header_timeout = 300ms;
  auto server = StartServer(options);
  ASSERT_NE(server, nullptr);

  const int silent = Connect(server->port());
  ASSERT_GE(silent, 0);
  ASSERT_TRUE(testproc::WaitUntil([&] { return server->connections_accepted() == 1; }, 5.0));
  const auto start = Clock::now();
  const HttpResponse r = Exchange(server->port(), Get("/metrics"), 3s);
  const auto elapsed = Clock::now() - start;
  EXPECT_EQ(r.status, 200) << r.raw;
  EXPECT_LT(elapsed, 2s) << "the second client waited for the silent one far past the timeout";
  // The silent client was dropped without a response.
  bool closed = false;
  const std::string got = ReadUntilClosed(silent, kDeadline, &closed);
  EXPECT_TRUE(closed);
  EXPECT_EQ(got, "");
  ::close(silent);
}

TEST_F(MetricsHttpServerTest, StopIsPromptWhileASilentClientIsConnected) {
  auto server = StartServer();  // the default 5 s header timeout
  ASSERT_NE(server, nullptr);
  const int port = server->port();
  const int silent = Connect(port);
  ASSERT_GE(silent, 0);
  ASSERT_TRUE(testproc::WaitUntil([&] { return server->connections_accepted() == 1; }, 5.0));
  const auto start = Clock::now();
  server->Stop();
  EXPECT_LT(Clock::now() - start, 500ms);
  server->Stop();  // idempotent
  bool closed = false;
  ReadUntilClosed(silent, kDeadline, &closed);
  EXPECT_TRUE(closed);
  ::close(silent);
  // Nothing is served after Stop().
  EXPECT_EQ(Exchange(port, Get("/metrics"), 500ms).status, 0);
  const auto destroy_start = Clock::now();
  server.reset();
  EXPECT_LT(Clock::now() - destroy_start, 500ms);
}

TEST_F(MetricsHttpServerTest, DestructorStopsAServerInUse) {
  auto server = StartServer();
  ASSERT_NE(server, nullptr);
  const int silent = Connect(server->port());
  ASSERT_GE(silent, 0);
  ASSERT_TRUE(testproc::WaitUntil([&] { return server->connections_accepted() == 1; }, 5.0));
  const auto start = Clock::now();
  server.reset();
  EXPECT_LT(Clock::now() - start, 500ms);
  ::close(silent);
}

// A client that half-closes after its request and then resets the connection mid-response puts
// the server's socket in the state where send() raises SIGPIPE unless told not to.
TEST_F(MetricsHttpServerTest, ClientGoneMidResponseDoesNotRaiseSigpipe) {
  const std::string long_value(4000, 'v');
  for (int i = 0; i < 2000; ++i) {  // an ~8 MB body: more than the socket buffers hold
    registry_.SetGauge("big", "", i, {{"i", std::to_string(i)}, {"pad", long_value}});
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
  EXPECT_EQ(r.Header("Content-Length"), std::to_string(r.body.size()));
  EXPECT_GT(r.body.size(), 8'000'000u);
}

TEST(MetricsHttpServerStartTest, BadAddressesAreErrorsNamingThem) {
  MetricsRegistry registry;
  // The rule of every address flag (common/util/host_port.h); a host name that does not resolve
  // ("no-such-host.invalid", RFC 2606) is bad input too.
  for (const std::string addr :
       {"300.1.1.1:80", "1.2.3.4.5:80", "x:y", ":99999", "127.0.0.1", "127.0.0.1:", "127.0.0.1:-1",
        "127.0.0.1:65536", "127.0.0.1:80x", "[::1", "[::1]9100", "[nope]:80", "bad_name!:80",
        "no-such-host.invalid:80", "::1:80"}) {
    const auto r = MetricsHttpServer::Start(addr, &registry);
    ASSERT_FALSE(r.ok()) << addr;
    EXPECT_EQ(r.status().code(), StatusCode::kInvalidArgument) << addr;
    EXPECT_NE(r.status().message().find("'" + addr + "'"), std::string::npos)
        << addr << ": " << r.status().message();
  }
  EXPECT_NE(MetricsHttpServer::Start(":99999", &registry).status().message().find("[0, 65535]"),
            std::string::npos);
}

TEST(MetricsHttpServerStartTest, PortInUseIsAnErrorNamingTheAddress) {
  MetricsRegistry registry;
  auto first = MetricsHttpServer::Start("127.0.0.1:0", &registry);
  ASSERT_TRUE(first.ok()) << first.status().ToString();
  const std::string addr = "127.0.0.1:" + std::to_string(first.value()->port());
  const auto second = MetricsHttpServer::Start(addr, &registry);
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), StatusCode::kUnavailable);
  EXPECT_NE(second.status().message().find("'" + addr + "'"), std::string::npos)
      << second.status().message();
  EXPECT_NE(second.status().message().find("bind"), std::string::npos) << second.status().message();
}

TEST(MetricsHttpServerStartTest, AcceptsLocalhostAndAllInterfaces) {
  MetricsRegistry registry;
  registry.SetGauge("x", "", 7);
  // An empty host is all interfaces, as for --listen; "localhost" is a host name like others.
  for (const std::string addr : {"localhost:0", "0.0.0.0:0", ":0"}) {
    auto server = MetricsHttpServer::Start(addr, &registry);
    ASSERT_TRUE(server.ok()) << addr << ": " << server.status().ToString();
    const HttpResponse r = Exchange(server.value()->port(), Get("/metrics"));
    EXPECT_EQ(r.status, 200) << addr;
    EXPECT_NE(r.body.find("\nx 7\n"), std::string::npos) << addr;
  }
}

}  // namespace
}  // namespace cotrain
