// Data-parallel learner ranks (learner/collective.h, learner/gloo_group.h), in one process: the
// collectives themselves, one minibatch step against the step on the ranks' rows together, whole
// CoTrainer updates that keep the ranks identical, and the errors: another config, weights that
// differ, a peer that stops, dies or hangs.
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <set>
#include <sstream>
#include <thread>
#include <vector>

#include "actor/sampler.h"
#include "common/config/config.h"
#include "common/util/cpu_affinity.h"
#include "learner/co_trainer.h"
#include "learner/gloo_group.h"
#include "learner/ppo.h"
#include "tests/testing/process.h"

namespace cotrain {
namespace {

// `world` ranks of one group, connected from one thread each (the rendezvous blocks until all
// have come); empty, with the ranks' errors reported, if any rank failed; `highest_first`: the
// threads start from the highest rank down, so that the others usually look for rank 0's store
// before it listens.
std::vector<std::unique_ptr<LearnerGroup>> LocalGroup(int world, double timeout_s = 60.0,
                                                      bool highest_first = false) {
  const std::string rendezvous = "127.0.0.1:" + std::to_string(FreeLoopbackPort());
  std::vector<std::unique_ptr<LearnerGroup>> groups(static_cast<size_t>(world));
  std::vector<Status> errors(static_cast<size_t>(world));
  std::vector<std::thread> threads;
  for (int i = 0; i < world; ++i) {
    const int r = highest_first ? world - 1 - i : i;
    threads.emplace_back([&, r] {
      GroupOptions o;
      o.world_size = world;
      o.rank = r;
      o.rendezvous = rendezvous;
      o.timeout_s = timeout_s;
      Result<std::unique_ptr<LearnerGroup>> g = ConnectLearnerGroup(o);
      if (g.ok()) {
        groups[static_cast<size_t>(r)] = std::move(*g);
      } else {
        errors[static_cast<size_t>(r)] = g.status();
      }
    });
  }
  for (auto& t : threads) t.join();
  bool all_connected = true;
  for (int r = 0; r < world; ++r) {
    EXPECT_TRUE(errors[static_cast<size_t>(r)].ok()) << errors[static_cast<size_t>(r)].message();
    all_connected = all_connected && errors[static_cast<size_t>(r)].ok();
  }
  // No group at all when a rank failed, so that the caller's ASSERT on the size stops the test
  // instead of a null rank crashing it.
  if (!all_connected) groups.clear();
  return groups;
}

// Runs fn(rank) on one thread per rank and waits for all.
void OnEveryRank(int world, const std::function<void(int)>& fn) {
  std::vector<std::thread> threads;
  for (int r = 0; r < world; ++r) threads.emplace_back(fn, r);
  for (auto& t : threads) t.join();
}

TEST(LearnerGroup, BadOptionsNameTheFlag) {
  GroupOptions o;
  o.world_size = 1;
  EXPECT_NE(ConnectLearnerGroup(o).status().message().find("--world-size 1"), std::string::npos);
  o.world_size = 2;
  o.rank = 2;
  EXPECT_NE(ConnectLearnerGroup(o).status().message().find("--rank 2"), std::string::npos);
  o.rank = 0;
  // The one rule of every address flag (common/util/host_port.h), and rank 0's store needs a
  // host and a port of its own.
  o.rendezvous = "localhost";
  EXPECT_NE(ConnectLearnerGroup(o).status().message().find("'localhost': expected HOST:PORT"),
            std::string::npos);
  o.rendezvous = "localhost:70000";
  EXPECT_NE(ConnectLearnerGroup(o).status().message().find("the port must be a number"),
            std::string::npos);
  o.rendezvous = "localhost:0";
  EXPECT_NE(ConnectLearnerGroup(o).status().message().find("a PORT of 1-65535"), std::string::npos);
  o.rendezvous = "127.0.0.1:1";
  o.cpu = AllowedCpus().back() + 1;  // a CPU this process may not use
  const Status cpu = ConnectLearnerGroup(o).status();
  EXPECT_EQ(cpu.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(cpu.message().find("--rank-cpu " + std::to_string(o.cpu) + " is not among the CPUs"),
            std::string::npos)
      << cpu.message();
}

TEST(LearnerGroup, RanksThatStartBeforeRankZeroMeetItWhenItComes) {
  auto groups = LocalGroup(3, 60.0, /*highest_first=*/true);
  ASSERT_EQ(groups.size(), 3u);
  std::vector<Status> st(3);
  std::vector<std::vector<double>> v(3);
  OnEveryRank(3, [&](int r) {
    v[static_cast<size_t>(r)] = {static_cast<double>(r + 1)};
    st[static_cast<size_t>(r)] =
        groups[static_cast<size_t>(r)]->control->SumDoubles(v[static_cast<size_t>(r)].data(), 1);
  });
  for (int r = 0; r < 3; ++r) {
    ASSERT_TRUE(st[static_cast<size_t>(r)].ok()) << st[static_cast<size_t>(r)].message();
    EXPECT_EQ(v[static_cast<size_t>(r)][0], 6.0);
  }
}

TEST(LearnerGroup, ARankWhoseRankZeroNeverListensFailsNamingTheStoreWithinTheTimeout) {
  GroupOptions o;
  o.world_size = 2;
  o.rank = 1;
  o.rendezvous = "127.0.0.1:" + std::to_string(FreeLoopbackPort());  // nothing listens there
  o.timeout_s = 1.0;
  const auto start = std::chrono::steady_clock::now();
  const Result<std::unique_ptr<LearnerGroup>> g = ConnectLearnerGroup(o);
  const double waited =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_FALSE(g.ok());
  EXPECT_EQ(g.status().code(), StatusCode::kUnavailable);
  const std::string& m = g.status().message();
  EXPECT_NE(m.find("learner rank 1 of 2"), std::string::npos) << m;
  EXPECT_NE(m.find("rank 0's store at " + o.rendezvous + " did not accept a connection"),
            std::string::npos)
      << m;
  EXPECT_NE(m.find("within 1 s"), std::string::npos) << m;
  EXPECT_GE(waited, 0.9);   // it kept trying for the whole timeout ...
  EXPECT_LT(waited, 30.0);  // ... and then gave up
}

TEST(LearnerGroup, SumsAndBroadcastsReachEveryRank) {
  constexpr int kWorld = 3;
  auto groups = LocalGroup(kWorld);
  ASSERT_EQ(groups.size(), 3u);
  std::vector<std::vector<float>> big(kWorld), small(kWorld), bcast(kWorld);
  std::vector<std::vector<double>> dbl(kWorld);
  std::vector<Status> st(kWorld);
  OnEveryRank(kWorld, [&](int r) {
    CollectiveChannel& ch = *groups[r]->agents[0];
    big[r].assign(10007, 0.0f);
    for (size_t i = 0; i < big[r].size(); ++i) big[r][i] = static_cast<float>(r + 1) * i;
    small[r] = {static_cast<float>(r), 1.0f};
    dbl[r] = {0.0, 0.0, 0.0};
    dbl[r][static_cast<size_t>(r)] = 1.5 + r;  // one-hot: every rank learns every rank's value
    bcast[r] = {static_cast<float>(10 * r + 1), static_cast<float>(10 * r + 2)};
    Status s = ch.SumFloats(big[r].data(), static_cast<int64_t>(big[r].size()));
    if (s.ok()) s = ch.SumFloats(small[r].data(), 2);
    if (s.ok()) s = ch.SumFloats(big[r].data(), static_cast<int64_t>(big[r].size()));  // again
    if (s.ok()) s = groups[r]->control->SumDoubles(dbl[r].data(), 3);
    if (s.ok()) s = ch.BroadcastFloats(bcast[r].data(), 2);
    st[r] = s;
  });
  for (int r = 0; r < kWorld; ++r) {
    ASSERT_TRUE(st[r].ok()) << st[r].message();
    EXPECT_EQ(groups[r]->rank(), r);
    EXPECT_EQ(groups[r]->world_size(), kWorld);
    // Summed twice: the first sum (1 + 2 + 3) * i, then three ranks of that.
    EXPECT_FLOAT_EQ(big[r][10000], 18.0f * 10000);
    EXPECT_FLOAT_EQ(small[r][0], 0.0f + 1.0f + 2.0f);
    EXPECT_FLOAT_EQ(small[r][1], 3.0f);
    EXPECT_EQ(dbl[r], (std::vector<double>{1.5, 2.5, 3.5}));
    EXPECT_EQ(bcast[r], (std::vector<float>{1.0f, 2.0f}));
    EXPECT_GT(groups[r]->seconds(), 0.0);
  }
}

// Issue 35: the two-rank sum above 64 KiB (TwoRankSum with the inbox-free notification) is the
// path paper.yaml's 135,000-float gradients take; the largest sum tested before had 10,007 floats.
// Repeated calls of one size reuse the one inbox, small sums between them the alternating two.
TEST(LearnerGroup, TwoRankSumsAbove64KiBAddExactlyCallAfterCall) {
  constexpr int kWorld = 2;
  constexpr int64_t kLarge = 135000;  // 540,000 bytes: with the notification
  static_assert(kLarge * sizeof(float) > 64 * 1024);
  auto groups = LocalGroup(kWorld);
  ASSERT_EQ(groups.size(), 2u);
  std::vector<std::vector<float>> big(kWorld), small(kWorld);
  std::vector<Status> st(kWorld);
  OnEveryRank(kWorld, [&](int r) {
    CollectiveChannel& ch = *groups[r]->agents[0];
    big[r].resize(kLarge);
    for (int64_t i = 0; i < kLarge; ++i) big[r][i] = static_cast<float>((r + 1) * (i % 1000));
    Status s;
    for (int call = 0; call < 4 && s.ok(); ++call) {
      s = ch.SumFloats(big[r].data(), kLarge);
      small[r] = {static_cast<float>(r + call), 1.0f};
      if (s.ok()) s = ch.SumFloats(small[r].data(), 2);
    }
    st[r] = s;
  });
  for (int r = 0; r < kWorld; ++r) {
    ASSERT_TRUE(st[r].ok()) << st[r].message();
    // (1 + 2) * x after the first call, doubled by each of the three others: 24 x, exact.
    for (int64_t i = 0; i < kLarge; i += 997) {
      ASSERT_EQ(big[r][i], 24.0f * static_cast<float>(i % 1000)) << "rank " << r << ", " << i;
    }
    EXPECT_EQ(big[r][kLarge - 1], 24.0f * static_cast<float>((kLarge - 1) % 1000));
    EXPECT_EQ(small[r], (std::vector<float>{0.0f + 1.0f + 2.0f * 3, 2.0f}));
  }
  EXPECT_EQ(big[0], big[1]);
}

// A bound sum (the per-minibatch gradient sum) is the copying sum on the caller's buffer, bit for
// bit, between other calls on its channel; it fails as a call does when a peer is silent.
TEST(LearnerGroup, BoundSumsAreTheCopyingSumsInPlace) {
  constexpr int64_t kN = 10007;
  // Three and more ranks: sums in a different order per rank would give different bits.
  for (int world : {2, 3, 4, 5}) {
    auto groups = LocalGroup(world);
    ASSERT_EQ(groups.size(), static_cast<size_t>(world));
    std::vector<std::vector<float>> bound(world), copied(world);
    std::vector<Status> st(world);
    OnEveryRank(world, [&](int r) {
      CollectiveChannel& ch = *groups[r]->agents[1];
      bound[r].resize(kN);
      for (int64_t i = 0; i < kN; ++i) bound[r][i] = 0.1f * static_cast<float>(r + 1) + 1e-3f * i;
      copied[r] = bound[r];
      std::unique_ptr<BoundSum> sum = ch.BindFloats(bound[r].data(), kN);
      std::vector<float> other = {1.0f};
      Status s = sum->Run();
      if (s.ok()) s = ch.SumFloats(copied[r].data(), kN);
      if (s.ok()) s = ch.SumFloats(other.data(), 1);
      if (s.ok()) s = sum->Run();  // the same buffer again: `world` ranks of the first sums
      if (s.ok()) s = ch.SumFloats(copied[r].data(), kN);
      st[r] = s;
    });
    float first = 0.0f;  // the first sum at i = 7, summed in rank order
    for (int r = 0; r < world; ++r) first += 0.1f * static_cast<float>(r + 1) + 7e-3f;
    for (int r = 0; r < world; ++r) {
      ASSERT_TRUE(st[r].ok()) << st[r].message();
      EXPECT_EQ(std::memcmp(bound[r].data(), copied[r].data(), sizeof(float) * kN), 0)
          << "rank " << r << " of " << world;
      EXPECT_EQ(std::memcmp(bound[r].data(), bound[0].data(), sizeof(float) * kN), 0)
          << "rank " << r << " of " << world << " holds other bits than rank 0";
      EXPECT_NEAR(bound[r][7], world * first, 1e-5 * world * first) << world;
    }
  }
  auto silent = LocalGroup(2, 2.0);
  ASSERT_EQ(silent.size(), 2u);
  std::vector<float> v(100, 1.0f);
  std::unique_ptr<BoundSum> alone = silent[0]->agents[0]->BindFloats(v.data(), 100);
  const Status s = alone->Run();
  EXPECT_EQ(s.code(), StatusCode::kUnavailable);
  EXPECT_NE(s.message().find("rank 1"), std::string::npos) << s.message();
  EXPECT_EQ(v, std::vector<float>(100, 1.0f));  // no partial sum left behind
}

// Calls in a row, one rank far ahead of the other: each call of a bound sum must add the other
// rank's data of that same call, never the next call's (the two-rank sum sends without waiting
// for the peer to have read its inbox), with a second bound sum of another size interleaved on
// the channel.
TEST(LearnerGroup, BoundSumsOfARankRunningAheadAddTheSameCallsData) {
  constexpr int kCalls = 300;
  constexpr int64_t kBig = 4099, kSmall = 3;
  for (int world : {2, 3}) {
    auto groups = LocalGroup(world);
    ASSERT_EQ(groups.size(), static_cast<size_t>(world));
    // Whole numbers below 2^24: every sum is exact, whatever the order, so a call that added
    // another call's data (off by a multiple of 1,000) shows as inequality.
    const auto value = [](int r, int call, int64_t i) {
      return static_cast<float>(1000 * (kCalls + call) + 10 * r + i % 7);
    };
    std::vector<int> wrong(static_cast<size_t>(world), 0);
    std::vector<Status> st(static_cast<size_t>(world));
    OnEveryRank(world, [&](int r) {
      CollectiveChannel& ch = *groups[r]->agents[0];
      std::vector<float> big(kBig), small(kSmall);
      std::unique_ptr<BoundSum> big_sum = ch.BindFloats(big.data(), kBig);
      std::unique_ptr<BoundSum> small_sum = ch.BindFloats(small.data(), kSmall);
      volatile double spin = 0.0;  // the last rank lags: work between its calls
      for (int call = 0; call < kCalls && st[r].ok(); ++call) {
        for (int64_t i = 0; i < kBig; ++i) big[i] = value(r, call, i);
        for (int64_t i = 0; i < kSmall; ++i) small[i] = value(r, -call, i);
        if (r == world - 1) {
          for (int k = 0; k < 20000; ++k) spin = spin + 1e-9 * k;
        }
        st[r] = big_sum->Run();
        if (st[r].ok() && call % 3 == 0) st[r] = small_sum->Run();
        if (!st[r].ok()) break;
        for (int64_t i = 0; i < kBig; i += 409) {
          float want = 0.0f;
          for (int q = 0; q < world; ++q) want += value(q, call, i);
          if (big[i] != want) ++wrong[r];
        }
        if (call % 3 == 0) {
          float want = 0.0f;
          for (int q = 0; q < world; ++q) want += value(q, -call, 1);
          if (small[1] != want) ++wrong[r];
        }
      }
    });
    for (int r = 0; r < world; ++r) {
      ASSERT_TRUE(st[r].ok()) << st[r].message();
      EXPECT_EQ(wrong[r], 0) << "rank " << r << " of " << world;
    }
  }
}

// Rows as PackBatch lays them out, random but well-formed (log-std and log-prob consistent).
torch::Tensor RandomRows(const PackedColumns& c, int64_t batch, uint64_t seed) {
  Rng rng(seed);
  torch::Tensor rows = torch::empty({batch, c.count()});
  float* r = rows.data_ptr<float>();
  for (int64_t i = 0; i < batch; ++i) {
    float* row = r + i * c.count();
    for (int k = 0; k < c.action(); ++k) row[k] = static_cast<float>(2.0 * rng.Uniform() - 1.0);
    const double m = 0.3 * rng.Normal(), ls = -0.5 + 0.2 * rng.Normal();
    const double z = rng.Normal();
    row[c.action()] = static_cast<float>(m + std::exp(ls) * z);
    row[c.logp()] = static_cast<float>(-0.5 * z * z - ls - 0.5 * std::log(2.0 * M_PI));
    row[c.mean()] = static_cast<float>(m);
    row[c.log_std()] = static_cast<float>(ls);
    row[c.advantage()] = static_cast<float>(rng.Normal());
    row[c.value_target()] = static_cast<float>(rng.Normal());
  }
  return rows;
}

Config SmallConfig() {
  Config cfg;
  cfg.train.num_envs = 8;
  cfg.train.fragment_length = 32;
  cfg.ppo.train_batch_size = 256;
  cfg.ppo.sgd_minibatch_size = 64;
  cfg.ppo.num_sgd_iter = 2;
  cfg.train.total_steps = 100000;
  cfg.train.num_threads = 1;
  return cfg;
}

// One minibatch on two ranks = one minibatch of both ranks' rows on one learner: the losses are
// means over rows, so the mean of the ranks' gradients is the gradient on their union.
TEST(LearnerGroup, MinibatchStepEqualsTheStepOnTheRanksRowsTogether) {
  const Config cfg = SmallConfig();
  for (AgentId agent : {AgentId::kObserver, AgentId::kTarget}) {
    auto groups = LocalGroup(2);
    ASSERT_EQ(groups.size(), 2u);
    std::unique_ptr<AgentLearner> ranks[2], alone;
    for (auto* l : {&ranks[0], &ranks[1], &alone}) {
      const ScopedTorchSeed seed(5);
      *l = std::make_unique<AgentLearner>(agent, cfg);
    }
    const PackedColumns& c = alone->columns();
    const torch::Tensor rows[2] = {RandomRows(c, 64, 11), RandomRows(c, 64, 12)};
    for (int step = 0; step < 3; ++step) {
      OnEveryRank(2, [&](int r) {
        ranks[r]->set_channel(groups[r]->agents[static_cast<int>(agent)].get());
        ranks[r]->UpdateMinibatch(rows[r], 1e-3, nullptr);
      });
      alone->UpdateMinibatch(torch::cat({rows[0], rows[1]}), 1e-3, nullptr);
    }
    ASSERT_TRUE(ranks[0]->group_error().ok()) << ranks[0]->group_error().message();
    ASSERT_TRUE(ranks[1]->group_error().ok());
    EXPECT_TRUE(torch::equal(ranks[0]->flat_params(), ranks[1]->flat_params()))
        << "the ranks' weights differ";
    const double diff = (ranks[0]->flat_params() - alone->flat_params()).abs().max().item<double>();
    EXPECT_LT(diff, 2e-6) << AgentName(agent);
    // And the step did something: the weights are not their initial values.
    const ScopedTorchSeed seed(5);
    AgentLearner fresh(agent, cfg);
    EXPECT_GT((fresh.flat_params() - alone->flat_params()).abs().max().item<double>(), 1e-4);
  }
}

std::vector<Fragment> Sample(const Config& cfg, uint64_t seed, int fragments,
                             const PolicyWeights* weights) {
  Sampler sampler(cfg, cfg.train.num_envs, seed);
  if (weights) {
    EXPECT_TRUE(sampler.SetWeights(*weights).ok());
  }
  std::vector<Fragment> out(static_cast<size_t>(fragments));
  for (Fragment& f : out) sampler.Sample(&f);
  return out;
}

// threads: train.num_threads of every rank; with 2 an agent's thread, once done, computes half of
// each of the other agent's minibatches while that agent's all-reduces run.
// *trained: rank 0's trained weights, both agents'.
// minibatch: ppo.sgd_minibatch_size (from 2 * AgentLearner::kMinHalfRows on, halved).
// world: ranks; rank r samples 1 fragment per batch when r is even, 2 when odd.
// pin: rank r gets the (r mod n)-th of the n CPUs this test may use as its LearnerGroup::cpu.
void RanksStayIdenticalAndCountAllBatches(int threads, int minibatch, std::vector<float>* trained,
                                          int world = 2, bool pin = false) {
  Config cfg = SmallConfig();
  cfg.train.num_threads = threads;
  cfg.ppo.sgd_minibatch_size = minibatch;
  // Value normalisation on: the value statistics compared below are the group's running ones, not
  // 0 against 0 (issue 35).
  cfg.ppo.value_normalization = true;
  auto groups = LocalGroup(world);
  ASSERT_EQ(groups.size(), static_cast<size_t>(world));
  const std::vector<int> cpus = AllowedCpus();
  ASSERT_FALSE(cpus.empty());
  if (pin) {
    for (int r = 0; r < world; ++r) groups[r]->cpu = cpus[static_cast<size_t>(r) % cpus.size()];
  }
  const auto fragments = [](int r) { return r % 2 == 0 ? 1 : 2; };
  int all_fragments = 0;
  for (int r = 0; r < world; ++r) all_fragments += fragments(r);
  std::vector<std::unique_ptr<CoTrainer>> t(static_cast<size_t>(world));
  for (int r = 0; r < world; ++r) {
    t[r] = std::make_unique<CoTrainer>(cfg);
    t[r]->SetGroup(groups[r].get());
    // Two threads: every half of the target's minibatches is the observer's thread's (so that
    // the bits compared are those of halves computed on the other thread).
    if (threads >= 2) {
      t[r]->learner(AgentId::kTarget).help_slot().set_leave_to_helper_for_testing(true);
    }
  }
  // Rank 1 starts elsewhere: the sync has to replace its weights with rank 0's.
  {
    torch::NoGradGuard ng;
    t[1]->learner(AgentId::kTarget).flat_params().add_(0.5f);
  }
  std::vector<Status> sync(static_cast<size_t>(world));
  OnEveryRank(world, [&](int r) { sync[r] = t[r]->SyncFromRankZero(); });
  for (int r = 0; r < world; ++r) ASSERT_TRUE(sync[r].ok()) << sync[r].message();
  std::vector<std::array<TrainReport, 3>> rep(static_cast<size_t>(world));
  std::vector<std::vector<int>> cpus_after(static_cast<size_t>(world));
  OnEveryRank(world, [&](int r) {
    for (int it = 0; it < 3; ++it) {
      const PolicyWeights w = t[r]->Weights();
      // Each rank its own samples: another seed, another number of fragments per batch.
      const std::vector<Fragment> batch = Sample(cfg, 100 + 10 * r + it, fragments(r), &w);
      rep[r][it] = t[r]->Train(batch);
    }
    cpus_after[r] = AllowedCpus();
  });
  for (int r = 0; r < world; ++r) {
    // With one thread per rank the agent that finishes last is moved in every update; the
    // calling thread has all its CPUs back.
    EXPECT_EQ(t[r]->pinned_updates(), pin && threads == 1 ? 3 : 0) << "rank " << r;
    EXPECT_EQ(t[r]->pinned_cpu(), pin && threads == 1 ? groups[r]->cpu : -1) << "rank " << r;
    EXPECT_TRUE(t[r]->pin_error().ok()) << t[r]->pin_error().message();
    EXPECT_EQ(cpus_after[r], cpus) << "rank " << r;
  }
  const int64_t steps = static_cast<int64_t>(cfg.train.num_envs) * cfg.train.fragment_length;
  for (int r = 0; r < world; ++r) {
    for (int it = 0; it < 3; ++it) {
      ASSERT_TRUE(rep[r][it].status.ok()) << rep[r][it].status.message();
      EXPECT_FALSE(rep[r][it].peer_stopped);
      EXPECT_EQ(rep[r][it].trained_steps, all_fragments * steps);
      EXPECT_EQ(rep[r][it].local_steps, fragments(r) * steps);
    }
    EXPECT_EQ(t[r]->counters().env_steps, 3 * all_fragments * steps);
    EXPECT_EQ(t[r]->version(), 3);
    const HelpSlot& slot = t[r]->learner(AgentId::kTarget).help_slot();
    if (threads >= 2) {
      EXPECT_GT(slot.run_by_helper(), 0) << "rank " << r;
      EXPECT_EQ(slot.run_by_owner(), 0) << "rank " << r;
    } else {
      EXPECT_EQ(slot.run_by_helper(), 0) << "rank " << r;
    }
  }
  for (int r = 1; r < world; ++r) {
    for (AgentId a : {AgentId::kObserver, AgentId::kTarget}) {
      EXPECT_TRUE(torch::equal(t[0]->learner(a).flat_params(), t[r]->learner(a).flat_params()))
          << AgentName(a) << ", rank " << r << " of " << world;
      EXPECT_TRUE(
          torch::equal(t[0]->learner(a).adam().exp_avg_sq, t[r]->learner(a).adam().exp_avg_sq));
      EXPECT_EQ(t[0]->learner(a).kl_coeff(), t[r]->learner(a).kl_coeff());
      EXPECT_NE(t[0]->learner(a).model()->vf->ret_mean_value(), 0.0) << AgentName(a);
      EXPECT_EQ(t[0]->learner(a).model()->vf->ret_mean_value(),
                t[r]->learner(a).model()->vf->ret_mean_value());
      // The KL and the value statistics are the group's: equal on every rank.
      EXPECT_EQ(rep[0][2].agents[static_cast<int>(a)].kl, rep[r][2].agents[static_cast<int>(a)].kl);
    }
    EXPECT_EQ(t[0]->CurrentLr(), t[r]->CurrentLr());
  }
  std::vector<Status> verify(static_cast<size_t>(world));
  OnEveryRank(world, [&](int r) { verify[r] = t[r]->VerifyIdenticalWeights(); });
  for (int r = 0; r < world; ++r) EXPECT_TRUE(verify[r].ok()) << verify[r].message();
  trained->clear();
  for (AgentId a : {AgentId::kObserver, AgentId::kTarget}) {
    const torch::Tensor p = t[0]->learner(a).flat_params().contiguous();
    trained->insert(trained->end(), p.data_ptr<float>(), p.data_ptr<float>() + p.numel());
  }

  // A rank whose weights moved on their own is found, on both ranks.
  {
    torch::NoGradGuard ng;
    t[1]->learner(AgentId::kObserver).flat_params()[7].add_(1e-3f);
  }
  OnEveryRank(world, [&](int r) { verify[r] = t[r]->VerifyIdenticalWeights(); });
  for (int r = 0; r < world; ++r) {
    EXPECT_EQ(verify[r].code(), StatusCode::kFailedPrecondition);
    EXPECT_NE(verify[r].message().find("learner ranks 1 differ"), std::string::npos)
        << verify[r].message();
  }
}

TEST(CoTrainerGroup, TwoRanksStayIdenticalAndCountBothBatches) {
  std::vector<float> trained;
  RanksStayIdenticalAndCountAllBatches(1, SmallConfig().ppo.sgd_minibatch_size, &trained);
}

// Three ranks: the sums must give every rank the same bits (a ring adds in a per-rank order).
// Ranks sharing a host's CPUs (--rank-cpu): where a thread runs changes no bits.
TEST(CoTrainerGroup, RanksGivenCpusOfTheirOwnTrainTheSameBits) {
  std::vector<float> free, pinned;
  RanksStayIdenticalAndCountAllBatches(1, SmallConfig().ppo.sgd_minibatch_size, &free);
  RanksStayIdenticalAndCountAllBatches(1, SmallConfig().ppo.sgd_minibatch_size, &pinned, 2, true);
  EXPECT_EQ(pinned, free);
}

// configs/default.yaml's own settings on two ranks, as the cluster trains them: the fixed
// targets of the pool played in part of the copies (their target steps masked), the central
// critic, value normalisation, per-agent step sizes, two threads that help each other. Only the
// batch is made small. The ranks end with the same bits, and each agent trained.
TEST(CoTrainerGroup, TheDefaultConfigTrainsIdenticallyOnTwoRanks) {
  Result<Config> loaded = LoadConfigFromFile("configs/default.yaml");
  ASSERT_TRUE(loaded.ok()) << loaded.status().message();
  Config cfg = *loaded;
  ASSERT_TRUE(cfg.model.central_critic);
  ASSERT_TRUE(cfg.ppo.value_normalization);
  ASSERT_TRUE(cfg.pool.enabled);
  ASSERT_FALSE(cfg.pool.fixed_targets.empty());
  ASSERT_GT(cfg.pool.fixed_probability, 0.0);
  ASSERT_GE(cfg.train.num_threads, 2);
  cfg.train.num_envs = 16;      // 16 x 32 steps a fragment
  cfg.pool.snapshot_every = 2;  // snapshots too (the default plays none of them: probability 0)
  constexpr int kIterations = 4;
  auto groups = LocalGroup(2);
  ASSERT_EQ(groups.size(), 2u);
  std::vector<std::unique_ptr<CoTrainer>> t(2);
  for (int r = 0; r < 2; ++r) {
    t[r] = std::make_unique<CoTrainer>(cfg);
    t[r]->SetGroup(groups[r].get());
  }
  const torch::Tensor initial[kNumAgents] = {
      t[0]->learner(AgentId::kObserver).flat_params().clone(),
      t[0]->learner(AgentId::kTarget).flat_params().clone()};
  std::vector<Status> sync(2);
  OnEveryRank(2, [&](int r) { sync[r] = t[r]->SyncFromRankZero(); });
  for (int r = 0; r < 2; ++r) ASSERT_TRUE(sync[r].ok()) << sync[r].message();
  std::vector<std::array<TrainReport, kIterations>> rep(2);
  int64_t masked_target_steps[2] = {0, 0};
  OnEveryRank(2, [&](int r) {
    for (int it = 0; it < kIterations; ++it) {
      const PolicyWeights w = t[r]->Weights();
      const std::vector<Fragment> batch = Sample(cfg, 300 + 10 * r + it, 2, &w);
      for (const Fragment& f : batch) {
        const AgentFragment& tf = f.agents[static_cast<int>(AgentId::kTarget)];
        for (size_t i = 0; i < tf.rewards.size(); ++i) masked_target_steps[r] += !tf.Trainable(i);
      }
      rep[r][it] = t[r]->Train(batch);
    }
  });
  for (int r = 0; r < 2; ++r) {
    // The fixed targets played some copies: those steps are not the co-trained target's.
    EXPECT_GT(masked_target_steps[r], 0) << "rank " << r;
    for (int it = 0; it < kIterations; ++it) {
      ASSERT_TRUE(rep[r][it].status.ok()) << rep[r][it].status.message();
      EXPECT_TRUE(rep[r][it].trained[0] && rep[r][it].trained[1]) << "rank " << r;
    }
    EXPECT_EQ(t[r]->version(), kIterations);
  }
  for (AgentId a : {AgentId::kObserver, AgentId::kTarget}) {
    const AgentLearner& l0 = t[0]->learner(a);
    const AgentLearner& l1 = t[1]->learner(a);
    EXPECT_TRUE(torch::equal(l0.flat_params(), l1.flat_params())) << AgentName(a);
    EXPECT_GT((l0.flat_params() - initial[static_cast<int>(a)]).abs().max().item<double>(), 1e-4)
        << AgentName(a) << " did not train";
    EXPECT_NE(l0.model()->vf->ret_mean_value(), 0.0) << AgentName(a);
    EXPECT_EQ(l0.model()->vf->ret_mean_value(), l1.model()->vf->ret_mean_value()) << AgentName(a);
    EXPECT_EQ(l0.model()->vf->ret_std_value(), l1.model()->vf->ret_std_value()) << AgentName(a);
    EXPECT_EQ(l0.kl_coeff(), l1.kl_coeff()) << AgentName(a);
    // The pool's snapshots (iterations 2 and 4) are the same weights on both ranks.
    const auto& s0 = t[0]->pool().snapshots(a);
    const auto& s1 = t[1]->pool().snapshots(a);
    ASSERT_EQ(s0.size(), 2u) << AgentName(a);
    ASSERT_EQ(s1.size(), s0.size());
    for (size_t i = 0; i < s0.size(); ++i) {
      ASSERT_EQ(s0[i].weights.size(), s1[i].weights.size());
      for (size_t j = 0; j < s0[i].weights.size(); ++j) {
        EXPECT_EQ(s0[i].weights[j].data, s1[i].weights[j].data)
            << AgentName(a) << " snapshot " << i << " " << s0[i].weights[j].name;
      }
    }
  }
  std::vector<Status> verify(2);
  OnEveryRank(2, [&](int r) { verify[r] = t[r]->VerifyIdenticalWeights(); });
  for (int r = 0; r < 2; ++r) EXPECT_TRUE(verify[r].ok()) << verify[r].message();
}

TEST(CoTrainerGroup, ThreeRanksStayIdenticalAndCountAllBatches) {
  std::vector<float> trained;
  RanksStayIdenticalAndCountAllBatches(1, SmallConfig().ppo.sgd_minibatch_size, &trained, 3);
}

TEST(CoTrainerGroup, TwoRanksOfTwoThreadsEachThatHelpEachOtherStayIdentical) {
  std::vector<float> one, two;
  const int halved = 2 * AgentLearner::kMinHalfRows;  // each rank has 256 or 512 rows
  RanksStayIdenticalAndCountAllBatches(1, halved, &one);
  RanksStayIdenticalAndCountAllBatches(2, halved, &two);
  // The same bits as with one thread per rank: the halves are summed in a fixed order.
  EXPECT_EQ(two, one);
}

TEST(CoTrainerGroup, AnotherConfigIsRefusedByName) {
  Config a = SmallConfig(), b = SmallConfig();
  b.ppo.lr = a.ppo.lr * 0.5;
  auto groups = LocalGroup(2);
  ASSERT_EQ(groups.size(), 2u);
  CoTrainer t0(a), t1(b);
  t0.SetGroup(groups[0].get());
  t1.SetGroup(groups[1].get());
  Status s[2];
  OnEveryRank(2, [&](int r) { s[r] = (r == 0 ? t0 : t1).SyncFromRankZero(); });
  for (int r = 0; r < 2; ++r) {
    EXPECT_EQ(s[r].code(), StatusCode::kFailedPrecondition);
    EXPECT_NE(s[r].message().find("learner ranks 1 run another config"), std::string::npos)
        << s[r].message();
  }
}

TEST(CoTrainerGroup, ARankThatStopsStopsTheOthersWithoutAnUpdate) {
  const Config cfg = SmallConfig();
  auto groups = LocalGroup(2);
  ASSERT_EQ(groups.size(), 2u);
  CoTrainer t0(cfg), t1(cfg);
  t0.SetGroup(groups[0].get());
  t1.SetGroup(groups[1].get());
  const std::vector<Fragment> batch = Sample(cfg, 7, 1, nullptr);
  TrainReport r0;
  Status stop;
  const torch::Tensor before = t0.learner(AgentId::kObserver).flat_params().clone();
  OnEveryRank(2, [&](int r) {
    if (r == 0) {
      r0 = t0.Train(batch);
    } else {
      stop = t1.AnnounceStop();
    }
  });
  ASSERT_TRUE(stop.ok()) << stop.message();
  ASSERT_TRUE(r0.status.ok()) << r0.status.message();
  EXPECT_TRUE(r0.peer_stopped);
  EXPECT_EQ(t0.version(), 0);
  EXPECT_EQ(t0.counters().env_steps, 0);
  EXPECT_TRUE(torch::equal(before, t0.learner(AgentId::kObserver).flat_params()));
}

// The TCP ports this process listens on (its own sockets' inodes in /proc/self/net/tcp).
std::set<int> OwnListeningPorts() {
  std::set<std::string> inodes;
  for (const auto& e : std::filesystem::directory_iterator("/proc/self/fd")) {
    std::error_code ec;
    const std::string target = std::filesystem::read_symlink(e.path(), ec).string();
    if (!ec && target.rfind("socket:[", 0) == 0) {
      inodes.insert(target.substr(8, target.size() - 9));
    }
  }
  std::set<int> ports;
  std::ifstream tcp("/proc/self/net/tcp");
  std::string line;
  std::getline(tcp, line);  // the header
  while (std::getline(tcp, line)) {
    std::istringstream in(line);
    std::string sl, local, remote, state, queues, timer, retransmits, uid, timeout, inode;
    in >> sl >> local >> remote >> state >> queues >> timer >> retransmits >> uid >> timeout >>
        inode;
    if (state == "0A" && inodes.count(inode) > 0) {  // 0A: LISTEN
      ports.insert(std::stoi(local.substr(local.find(':') + 1), nullptr, 16));
    }
  }
  return ports;
}

// A connection to 127.0.0.1:port that sends what a metrics scraper sends; its fd, or -1.
int StrayConnection(int port) {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (fd < 0 || connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof(a)) != 0) {
    if (fd >= 0) close(fd);
    return -1;
  }
  const char kGet[] = "GET /metrics HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n";
  if (send(fd, kGet, sizeof(kGet) - 1, MSG_NOSIGNAL) < 0) {
    close(fd);
    return -1;
  }
  return fd;
}

// A Gloo pair takes the first connection that reaches its port (docs/cluster.md). A stranger
// that connects to a rank's pair while the ranks meet must leave every rank with an error within
// the timeout: at the rendezvous, or at the first collective of a rank whose pair it took. No
// crash, no hang, no group that sums with it. Rank 0 comes first; the stranger connects to its
// listening pairs before rank 1 comes. Whether rank 0's pair listens or connects depends on the
// two ports, so the meeting is repeated until the stranger took a pair.
TEST(LearnerGroup, AStrayConnectionWhileTheRanksMeetIsAnErrorNotACrashOrAHang) {
  constexpr double kTimeout = 3.0;
  int taken = 0;
  for (int attempt = 0; attempt < 16 && taken == 0; ++attempt) {
    const int store_port = FreeLoopbackPort();
    GroupOptions o;
    o.world_size = 2;
    o.rendezvous = "127.0.0.1:" + std::to_string(store_port);
    o.timeout_s = kTimeout;
    std::array<Result<std::unique_ptr<LearnerGroup>>, 2> g = {Unavailable("not run"),
                                                              Unavailable("not run")};
    const auto connect = [&](int rank) {
      GroupOptions r = o;
      r.rank = rank;
      g[static_cast<size_t>(rank)] = ConnectLearnerGroup(r);
    };
    const auto start = std::chrono::steady_clock::now();
    std::thread rank0(connect, 0);
    std::vector<int> strays;
    ASSERT_TRUE(testproc::WaitUntil(
        [&] {
          for (int port : OwnListeningPorts()) {
            if (port == store_port) continue;
            if (const int fd = StrayConnection(port); fd >= 0) strays.push_back(fd);
          }
          return !strays.empty();
        },
        10.0));
    std::thread rank1(connect, 1);
    rank0.join();
    rank1.join();
    if (g[0].ok() && g[1].ok()) {  // rank 0's pair connected out: the stranger took nothing
      std::array<Status, 2> st;
      std::array<std::vector<double>, 2> v = {std::vector<double>{1.0}, {2.0}};
      OnEveryRank(2, [&](int r) {
        st[r] = (*g[static_cast<size_t>(r)])->control->SumDoubles(v[r].data(), 1);
      });
      EXPECT_TRUE(st[0].ok() && st[1].ok()) << st[0].message() << " / " << st[1].message();
      EXPECT_EQ(v[0][0], 3.0);
      for (int fd : strays) close(fd);
      continue;
    }
    ++taken;
    for (int r = 0; r < 2; ++r) {
      if (!g[static_cast<size_t>(r)].ok()) {
        const std::string& m = g[static_cast<size_t>(r)].status().message();
        EXPECT_NE(m.find("learner rank " + std::to_string(r) + " of 2: rendezvous at " +
                         o.rendezvous + " failed ("),
                  std::string::npos)
            << m;
        continue;
      }
      // The rank whose pair the stranger took thinks it has a group; its first collective
      // must fail, not sum with the stranger.
      std::vector<double> v = {1.0};
      const Status s = (*g[static_cast<size_t>(r)])->control->SumDoubles(v.data(), 1);
      EXPECT_FALSE(s.ok()) << "rank " << r << " summed with a stranger: " << v[0];
      EXPECT_EQ(v[0], 1.0);
    }
    const double took =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_LT(took, 4 * kTimeout + 5.0);  // every rank gave up within its timeouts
    for (int fd : strays) close(fd);
  }
  EXPECT_EQ(taken, 1) << "in 16 meetings the stranger never took a pair";
}

TEST(LearnerGroup, ADeadOrSilentPeerIsAnErrorNamingItWithinTheTimeout) {
  // A silent peer: rank 1 never joins the sum; rank 0 gives up after the 2 s timeout.
  {
    auto groups = LocalGroup(2, 2.0);
    ASSERT_EQ(groups.size(), 2u);
    std::vector<float> v(100, 1.0f);
    const auto start = std::chrono::steady_clock::now();
    const Status s = groups[0]->agents[0]->SumFloats(v.data(), 100);
    const double waited =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_EQ(s.code(), StatusCode::kUnavailable);
    EXPECT_NE(s.message().find("rank 1"), std::string::npos) << s.message();
    EXPECT_NE(s.message().find("within 2 s"), std::string::npos) << s.message();
    EXPECT_LT(waited, 30.0);
    // The channel stays failed: no second wait.
    EXPECT_EQ(groups[0]->agents[0]->SumFloats(v.data(), 100).code(), StatusCode::kUnavailable);
  }
  // A dead peer: rank 1's group is gone (its sockets closed) while rank 0 waits.
  {
    auto groups = LocalGroup(2, 60.0);
    ASSERT_EQ(groups.size(), 2u);
    std::vector<float> v(100, 1.0f);
    Status s;
    std::thread waiter([&] { s = groups[0]->agents[1]->SumFloats(v.data(), 100); });
    groups[1].reset();
    const auto start = std::chrono::steady_clock::now();
    waiter.join();
    const double waited =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    EXPECT_EQ(s.code(), StatusCode::kUnavailable);
    EXPECT_NE(s.message().find("target channel"), std::string::npos) << s.message();
    EXPECT_NE(s.message().find("rank 1"), std::string::npos) << s.message();
    EXPECT_LT(waited, 30.0);  // well before the 60 s timeout: the closed socket is seen at once
  }
}

}  // namespace
}  // namespace cotrain
