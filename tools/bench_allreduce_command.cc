// `cotrain bench allreduce`: the cost of one sum over learner ranks (docs/cluster.md, "Learner
// ranks"), per call, for several message sizes: the learner group's own channel (Gloo's ring
// all-reduce on synchronous TCP pairs, learner/gloo_group.h) and, for comparison, LibTorch's
// c10d::ProcessGroupGloo. The ranks are threads of this process on loopback, one per rank.
#include <CLI/CLI.hpp>
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <memory>
#include <thread>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#include <vector>

#include "learner/gloo_group.h"
#include "tools/commands.h"

namespace cotrain {
namespace {

using Clock = std::chrono::steady_clock;

struct BenchAllreduceOptions {
  std::string floats = "64,9500,135000";
  int ranks = 2;
  int calls = 2000;
  std::string backend = "both";
};

// Runs `body(rank)` on one thread per rank and returns rank 0's result.
template <typename F>
double OnRanks(int ranks, F body) {
  std::vector<double> out(static_cast<size_t>(ranks), 0.0);
  std::vector<std::thread> threads;
  for (int r = 0; r < ranks; ++r) threads.emplace_back([&, r] { out[r] = body(r); });
  for (auto& t : threads) t.join();
  return out[0];
}

// Microseconds per bound sum of `n` floats on the group's observer channel; < 0 on an error.
double GroupMicros(int ranks, int64_t n, int calls) {
  const std::string rendezvous = "127.0.0.1:" + std::to_string(FreeLoopbackPort());
  return OnRanks(ranks, [&](int r) {
    GroupOptions o;
    o.world_size = ranks;
    o.rank = r;
    o.rendezvous = rendezvous;
    o.timeout_s = 60.0;
    Result<std::unique_ptr<LearnerGroup>> g = ConnectLearnerGroup(o);
    if (!g.ok()) {
      std::fprintf(stderr, "bench allreduce: %s\n", g.status().message().c_str());
      return -1.0;
    }
    CollectiveChannel& ch = *(*g)->agents[0];
    std::vector<float> v(static_cast<size_t>(n), 1.0f);
    // Bound to the buffer, as each minibatch's gradient sum is (AgentLearner::UpdateMinibatch).
    const std::unique_ptr<BoundSum> sum = ch.BindFloats(v.data(), n);
    for (int i = 0; i < 20; ++i) {
      if (!sum->Run().ok()) return -1.0;
    }
    const auto start = Clock::now();
    for (int i = 0; i < calls; ++i) {
      if (!sum->Run().ok()) return -1.0;
    }
    return 1e6 * std::chrono::duration<double>(Clock::now() - start).count() / calls;
  });
}

// Microseconds per c10d::ProcessGroupGloo::allreduce of `n` floats (a float tensor).
double ProcessGroupMicros(int ranks, int64_t n, int calls) {
  const int port = FreeLoopbackPort();
  return OnRanks(ranks, [&](int r) {
    try {
      c10d::TCPStoreOptions so;
      so.port = static_cast<uint16_t>(port);
      so.isServer = r == 0;
      so.numWorkers = static_cast<size_t>(ranks);
      so.timeout = std::chrono::seconds(60);
      auto store = c10::make_intrusive<c10d::TCPStore>("127.0.0.1", so);
      auto po = c10d::ProcessGroupGloo::Options::create();
      po->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1"));
      po->threads = 1;
      c10d::ProcessGroupGloo pg(store, r, ranks, po);
      std::vector<at::Tensor> t = {torch::ones({n})};
      for (int i = 0; i < 20; ++i) pg.allreduce(t)->wait();
      const auto start = Clock::now();
      for (int i = 0; i < calls; ++i) pg.allreduce(t)->wait();
      return 1e6 * std::chrono::duration<double>(Clock::now() - start).count() / calls;
    } catch (const std::exception& e) {
      std::fprintf(stderr, "bench allreduce: process group: %s\n", e.what());
      return -1.0;
    }
  });
}

int RunBenchAllreduce(const BenchAllreduceOptions& o) {
  std::vector<int64_t> sizes;
  for (const std::string& s : SplitList(o.floats)) {
    try {
      const long long n = std::stoll(s);
      if (n < 1) throw std::invalid_argument(s);
      sizes.push_back(n);
    } catch (const std::exception&) {
      return CommandError("bench allreduce", "--floats: '" + s + "' is not a positive integer");
    }
  }
  const bool group = o.backend == "both" || o.backend == "group";
  const bool pg = o.backend == "both" || o.backend == "process-group";
  std::printf("bench allreduce: %d ranks (threads of this process, loopback TCP), %d calls each\n",
              o.ranks, o.calls);
  for (const int64_t n : sizes) {
    // The process group is ~30x slower per call: fewer calls keep the run short.
    const int pg_calls = std::max(1, o.calls / 10);
    const double g = group ? GroupMicros(o.ranks, n, o.calls) : 0.0;
    const double p = pg ? ProcessGroupMicros(o.ranks, n, pg_calls) : 0.0;
    if (g < 0 || p < 0) return CommandError("bench allreduce", "a collective failed (above)");
    std::printf("  %8lld floats:", static_cast<long long>(n));
    if (group) std::printf("  group (Gloo, bound, sync pairs) %8.1f us/call", g);
    if (pg) std::printf("  c10d::ProcessGroupGloo %8.1f us/call (%d calls)", p, pg_calls);
    std::printf("\n");
    std::fflush(stdout);
  }
  return 0;
}

}  // namespace

void AddBenchAllreduceCommand(CLI::App& bench, int* exit_code) {
  auto o = std::make_shared<BenchAllreduceOptions>();
  CLI::App* c = bench.add_subcommand(
      "allreduce", "microseconds per sum over learner ranks (the group vs c10d's process group)");
  c->add_option("--floats", o->floats, "message sizes, floats, comma-separated")
      ->capture_default_str();
  c->add_option("--ranks", o->ranks, "ranks (threads)")
      ->check(CLI::Range(2, 64))
      ->capture_default_str();
  c->add_option("--calls", o->calls, "timed calls per size (the process group: a tenth)")
      ->check(CLI::Range(1, 10000000))
      ->capture_default_str();
  c->add_option("--backend", o->backend, "group, process-group or both")
      ->check(CLI::IsMember({"group", "process-group", "both"}))
      ->capture_default_str();
  c->callback([o, exit_code] { *exit_code = RunBenchAllreduce(*o); });
}

}  // namespace cotrain
