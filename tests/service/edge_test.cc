// The learner's edge without a trainer: validation as a pure function, and the callback service
// over real gRPC refusing bad messages (wrong protocol version, NaN, wrong shapes, oversized,
// unknown actor) while staying up, plus queue backpressure.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "cotrain/v1/learner.grpc.pb.h"
#include "learner/server/service.h"
#include "learner/server/validate.h"
#include "proto/wire/convert.h"
#include "proto/wire/protocol.h"
#include "tests/testing/configs.h"
#include "tests/testing/fragments.h"
#include "tests/testing/process.h"

namespace cotrain::server {
namespace {

namespace v1 = cotrain::v1;

Config SmallConfig() { return testing::EdgeConfig(); }

Fragment MakeFragment(int envs, int length, int64_t version) {
  Fragment f = testing::UniformFragment(envs, length, version);
  // One truncated step in env 0 at the last time step, with its final observation.
  for (int a = 0; a < kNumAgents; ++a) {
    f.agents[a].truncated[static_cast<size_t>(length - 1) * envs] = 1;
    f.agents[a].truncated_obs.assign(f.agents[a].obs_dim, 0.3f);
  }
  f.episodes.push_back({12.5, length, 100.0, false});
  return f;
}

v1::RolloutFragment MakeMsg(const std::string& actor, int envs, int length, int64_t version,
                            uint64_t seq = 0) {
  v1::RolloutFragment m;
  wire::ToProto(MakeFragment(envs, length, version), actor, seq, &m);
  return m;
}

TEST(ValidateTest, AcceptsAWellFormedFragmentAndRoundTrips) {
  const Config c = SmallConfig();
  const ExpectedShapes s = ShapesFor(c, 4);
  const v1::RolloutFragment m = MakeMsg("a", 4, 8, 0);
  EXPECT_TRUE(ValidateFragment(m, &s, 0, 1 << 20).ok());
  const Fragment f = wire::FromProto(m);
  EXPECT_EQ(f.env_steps(), 32);
  EXPECT_EQ(f.agents[1].obs.size(), 32u * 4);
  EXPECT_EQ(f.agents[0].truncated_obs.size(), 6u);
  ASSERT_EQ(f.episodes.size(), 1u);
  EXPECT_DOUBLE_EQ(f.episodes[0].observer_return, 12.5);
}

TEST(ValidateTest, RefusesWithMessagesNamingTheProblem) {
  const Config c = SmallConfig();
  const ExpectedShapes s = ShapesFor(c, 4);
  {
    const Status st = ValidateFragment(MakeMsg("a", 4, 8, 0), nullptr, 0, 1 << 20);
    EXPECT_EQ(st.code(), StatusCode::kFailedPrecondition);
    EXPECT_NE(st.message().find("unknown actor"), std::string::npos) << st.message();
  }
  {
    v1::RolloutFragment m = MakeMsg("a", 4, 8, 0);
    m.mutable_agents(1)->set_rewards(3, std::nanf(""));
    const Status st = ValidateFragment(m, &s, 0, 1 << 20);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(st.message().find("target.rewards[3] is not finite"), std::string::npos)
        << st.message();
  }
  {
    v1::RolloutFragment m = MakeMsg("a", 4, 8, 0);
    m.mutable_agents(0)->mutable_obs()->RemoveLast();
    const Status st = ValidateFragment(m, &s, 0, 1 << 20);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(st.message().find("observer.obs has 191 values, expected 192"), std::string::npos)
        << st.message();
  }
  {
    const Status st = ValidateFragment(MakeMsg("a", 5, 8, 0), &s, 0, 1 << 20);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(st.message().find("expected 8 x 4"), std::string::npos) << st.message();
  }
  {
    const Status st = ValidateFragment(MakeMsg("a", 4, 8, 7), &s, 3, 1 << 20);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(st.message().find("policy_version 7"), std::string::npos) << st.message();
  }
  {
    v1::RolloutFragment m = MakeMsg("a", 4, 8, 0);
    (*m.mutable_agents(0)->mutable_terminated())[0] = 2;
    EXPECT_EQ(ValidateFragment(m, &s, 0, 1 << 20).code(), StatusCode::kInvalidArgument);
  }
  {
    v1::RolloutFragment m = MakeMsg("a", 4, 8, 0);
    m.mutable_episodes(0)->set_length(100000);
    EXPECT_EQ(ValidateFragment(m, &s, 0, 1 << 20).code(), StatusCode::kInvalidArgument);
  }
  {
    v1::RolloutFragment m = MakeMsg("a", 4, 8, 0);
    m.mutable_agents()->SwapElements(0, 1);
    EXPECT_EQ(ValidateFragment(m, &s, 0, 1 << 20).code(), StatusCode::kInvalidArgument);
  }
  {
    const Status st = ValidateFragment(MakeMsg("a", 4, 8, 0), &s, 0, 100);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument);
    EXPECT_NE(st.message().find("over the message limit"), std::string::npos) << st.message();
  }
}

// The opponent-pool fields: per-step trainable masks, pool episodes, pool snapshots.
TEST(ValidateTest, PoolFieldsRoundTripAndAreChecked) {
  const Config c = SmallConfig();
  const ExpectedShapes s = ShapesFor(c, 4);
  Fragment f = MakeFragment(4, 8, 0);
  f.agents[0].trainable.assign(32, 1);
  f.agents[1].trainable.assign(32, 1);
  f.agents[1].trainable[5] = 0;
  f.pool_episodes.push_back({AgentId::kObserver, 3, {7.5, 8, 200.0, false}});
  v1::RolloutFragment m;
  wire::ToProto(f, "a", 0, &m);
  ASSERT_TRUE(ValidateFragment(m, &s, 0, 1 << 20).ok());
  const Fragment back = wire::FromProto(m);
  EXPECT_EQ(back.agents[1].trainable, f.agents[1].trainable);
  EXPECT_FALSE(back.agents[1].Trainable(5));
  ASSERT_EQ(back.pool_episodes.size(), 1u);
  EXPECT_EQ(back.pool_episodes[0].learner, AgentId::kObserver);
  EXPECT_EQ(back.pool_episodes[0].snapshot_id, 3);
  EXPECT_DOUBLE_EQ(back.pool_episodes[0].stats.observer_return, 7.5);
  ASSERT_EQ(back.episodes.size(), 1u);
  // Without the pool nothing is sent and every step is trainable.
  const Fragment plain = wire::FromProto(MakeMsg("a", 4, 8, 0));
  EXPECT_TRUE(plain.agents[0].trainable.empty());
  EXPECT_TRUE(plain.agents[0].Trainable(7));

  const auto refused = [&](v1::RolloutFragment bad, const std::string& what) {
    const Status st = ValidateFragment(bad, &s, 0, 1 << 20);
    EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << what;
    EXPECT_NE(st.message().find(what), std::string::npos) << st.message();
  };
  {
    v1::RolloutFragment bad = m;
    (*bad.mutable_agents(0)->mutable_trainable())[2] = 2;
    refused(bad, "observer.trainable[2] is 2");
  }
  {
    v1::RolloutFragment bad = m;
    bad.mutable_agents(1)->mutable_trainable()->pop_back();
    refused(bad, "target.trainable has 31 values, expected 32");
  }
  {
    v1::RolloutFragment bad = m;
    (*bad.mutable_agents(0)->mutable_trainable())[5] = 0;
    refused(bad, "step 5 is untrainable for both agents");
  }
  {
    v1::RolloutFragment bad = m;
    bad.mutable_pool_episodes(0)->set_snapshot_id(-1);
    refused(bad, "pool episode 0 has learner 0, snapshot_id -1");
  }
  {
    v1::RolloutFragment bad = m;
    bad.mutable_pool_episodes(0)->set_learner(static_cast<v1::Agent>(7));
    refused(bad, "pool episode 0 has learner 7");
  }
  {
    // A fixed member that this run's config does not have (SmallConfig lists none).
    v1::RolloutFragment bad = m;
    bad.mutable_pool_episodes(0)->set_snapshot_id(-1);
    bad.mutable_pool_episodes(0)->set_fixed_member(1);
    refused(bad, "fixed_member 1");
  }
  {
    // With two fixed targets the observer's episode against the second one is accepted and
    // arrives as member 2, as on the wire; a third is refused.
    Config with = c;
    with.pool.enabled = true;
    with.pool.fixed_targets = {"p", "random"};
    with.pool.fixed_probability = 0.5;
    const ExpectedShapes sf = ShapesFor(with, 4);
    v1::RolloutFragment ok = m;
    ok.mutable_pool_episodes(0)->set_snapshot_id(-1);
    ok.mutable_pool_episodes(0)->set_fixed_member(2);
    ASSERT_TRUE(ValidateFragment(ok, &sf, 0, 1 << 20).ok());
    EXPECT_EQ(wire::FromProto(ok).pool_episodes[0].fixed_member, 2);
    ok.mutable_pool_episodes(0)->set_fixed_member(3);
    EXPECT_EQ(ValidateFragment(ok, &sf, 0, 1 << 20).code(), StatusCode::kInvalidArgument);
    ok.mutable_pool_episodes(0)->set_fixed_member(1);
    ok.mutable_pool_episodes(0)->set_learner(
        v1::AGENT_TARGET);  // the target has no fixed observers
    EXPECT_EQ(ValidateFragment(ok, &sf, 0, 1 << 20).code(), StatusCode::kInvalidArgument);
  }
  {
    v1::RolloutFragment bad = m;
    bad.mutable_pool_episodes(0)->mutable_stats()->set_ospa(std::nan(""));
    refused(bad, "pool episode 0 has return");
  }
  {
    v1::RolloutFragment bad = m;
    for (int i = 0; i < 32; ++i) *bad.add_pool_episodes() = m.pool_episodes(0);
    refused(bad, "more finished episodes than steps");
  }

  // Pool snapshots ride on the weights message.
  PolicyWeights w;
  w.version = 4;
  w.agents[0].push_back({"l0.weight", {1, 2}, {1.0f, 2.0f}});
  w.agents[1].push_back({"l0.weight", {1, 1}, {3.0f}});
  w.pool.push_back({AgentId::kTarget, 2, 0.25, {{"l0.weight", {1, 1}, {-1.0f}}}});
  v1::WeightsUpdate u;
  wire::ToProto(w, &u);
  const PolicyWeights wb = wire::FromProto(u);
  ASSERT_EQ(wb.pool.size(), 1u);
  EXPECT_EQ(wb.pool[0].agent, AgentId::kTarget);
  EXPECT_EQ(wb.pool[0].id, 2);
  EXPECT_DOUBLE_EQ(wb.pool[0].probability, 0.25);
  ASSERT_EQ(wb.pool[0].weights.size(), 1u);
  EXPECT_EQ(wb.pool[0].weights[0].data, std::vector<float>{-1.0f});
  EXPECT_EQ(wb.agents[0][0].data, (std::vector<float>{1.0f, 2.0f}));
}

// Every array of VisitArrays, by name, as a float vector (flags widened), for both agents.
std::map<std::string, std::vector<float>> ArraysByName(const Fragment& f) {
  std::map<std::string, std::vector<float>> out;
  for (int a = 0; a < kNumAgents; ++a) {
    VisitArrays(f.agents[a],
                [&](const char* name, const auto& values, const ArrayShape&, const char*) {
                  out[std::string(AgentName(static_cast<AgentId>(a))) + "." + name].assign(
                      values.begin(), values.end());
                });
  }
  return out;
}

// The conversion follows VisitArrays: an array added there but not given a wire field in
// convert.cc (or given another array's field) comes back empty or changed, and is named here.
TEST(ConvertTest, EveryVisitedArrayRoundTripsThroughTheWire) {
  Fragment f = testing::DistinctFragment(3, 5);
  f.episodes.push_back({1.5, 4, 50.0, true});
  f.pool_episodes.push_back({AgentId::kTarget, 9, {-2.5, 3, 70.0, false}});
  f.pool_episodes.push_back({AgentId::kObserver, -1, {0.5, 2, 80.0, true}, /*fixed_member=*/2});
  v1::RolloutFragment m;
  wire::ToProto(f, "a", 4, &m);
  const Fragment back = wire::FromProto(m);
  const auto want = ArraysByName(f);
  const auto got = ArraysByName(back);
  ASSERT_FALSE(want.empty());
  for (const auto& [name, values] : want) {
    ASSERT_FALSE(values.empty()) << name;
    EXPECT_EQ(got.at(name), values) << name << " changed in the round trip through the wire";
  }
  for (int a = 0; a < kNumAgents; ++a) {
    EXPECT_EQ(back.agents[a].agent, f.agents[a].agent);
    EXPECT_EQ(back.agents[a].num_envs, 3);
    EXPECT_EQ(back.agents[a].length, 5);
    EXPECT_EQ(back.agents[a].obs_dim, f.agents[a].obs_dim);
  }
  EXPECT_EQ(back.policy_version, f.policy_version);
  ASSERT_EQ(back.episodes.size(), 1u);
  EXPECT_EQ(back.episodes[0].length, 4);
  ASSERT_EQ(back.pool_episodes.size(), 2u);
  EXPECT_EQ(back.pool_episodes[0].learner, AgentId::kTarget);
  EXPECT_EQ(back.pool_episodes[0].snapshot_id, 9);
  EXPECT_EQ(back.pool_episodes[0].fixed_member, 0);
  EXPECT_EQ(back.pool_episodes[1].snapshot_id, -1);
  EXPECT_EQ(back.pool_episodes[1].fixed_member, 2);
  EXPECT_EQ(m.pool_episodes(1).fixed_member(), 2);  // one encoding: the wire's
  EXPECT_DOUBLE_EQ(back.pool_episodes[1].stats.ospa, 80.0);
}

// ValidateFragment checks the size of every array of VisitArrays and names it.
TEST(ValidateTest, EveryVisitedArrayIsSizeCheckedByName) {
  const Config c = SmallConfig();
  const ExpectedShapes s = ShapesFor(c, 4);
  Fragment good = MakeFragment(4, 8, 0);
  for (AgentFragment& g : good.agents) g.trainable.assign(32, 1);
  {
    v1::RolloutFragment m;
    wire::ToProto(good, "a", 0, &m);
    ASSERT_TRUE(ValidateFragment(m, &s, 0, 1 << 20).ok());
  }
  int checked = 0;
  for (int a = 0; a < kNumAgents; ++a) {
    std::vector<std::string> names;
    VisitArrays(good.agents[a], [&](const char* name, const auto&, const ArrayShape&, const char*) {
      names.push_back(name);
    });
    for (size_t k = 0; k < names.size(); ++k) {
      Fragment bad = good;
      size_t want = 0;
      size_t j = 0;
      VisitArrays(bad.agents[a], [&](const char*, auto& values, const ArrayShape&, const char*) {
        if (j++ != k) return;
        want = values.size();
        values.pop_back();
      });
      v1::RolloutFragment m;
      wire::ToProto(bad, "a", 0, &m);
      const Status st = ValidateFragment(m, &s, 0, 1 << 20);
      std::ostringstream what;
      what << AgentName(static_cast<AgentId>(a)) << "." << names[k] << " has " << want - 1
           << " values, expected " << want;
      EXPECT_EQ(st.code(), StatusCode::kInvalidArgument) << what.str();
      EXPECT_NE(st.message().find(what.str()), std::string::npos) << st.message();
      ++checked;
    }
  }
  EXPECT_EQ(checked, static_cast<int>(ArraysByName(good).size()));
}

// FragmentBytesEstimate bounds the largest fragment of a shape (every step truncated, trainable
// sent) from above, within its fixed allowance for framing.
TEST(ValidateTest, BytesEstimateBoundsTheLargestFragment) {
  const Config c = SmallConfig();
  const ExpectedShapes s = ShapesFor(c, 4);
  Fragment f = testing::UniformFragment(4, c.train.fragment_length, 0);
  for (AgentFragment& g : f.agents) {
    g.truncated.assign(g.truncated.size(), 1);
    g.truncated_obs.assign(g.truncated.size() * g.obs_dim, 0.3f);
    g.trainable.assign(g.truncated.size(), 1);
  }
  v1::RolloutFragment m;
  wire::ToProto(f, "actor-with-a-name", 123456, &m);
  m.set_sample_seconds(1.5);
  ASSERT_TRUE(ValidateFragment(m, &s, 0, 1 << 20).ok());
  const size_t estimate = FragmentBytesEstimate(s);
  EXPECT_LE(m.ByteSizeLong(), estimate);
  EXPECT_GT(m.ByteSizeLong() + 1024 + 2 * 64, estimate);
}

TEST(ValidateTest, HelloChecksProtocolVersionAndSize) {
  const Config c = SmallConfig();
  v1::HelloRequest h;
  h.set_protocol_version(wire::kProtocolVersion);
  h.set_num_envs(4);
  EXPECT_TRUE(ValidateHello(h, c, 1 << 20).ok());
  h.set_protocol_version(wire::kProtocolVersion + 1);
  EXPECT_EQ(ValidateHello(h, c, 1 << 20).code(), StatusCode::kFailedPrecondition);
  h.set_protocol_version(wire::kProtocolVersion);
  h.set_num_envs(0);
  EXPECT_EQ(ValidateHello(h, c, 1 << 20).code(), StatusCode::kInvalidArgument);
  h.set_num_envs(60000);  // 60000 x 8 steps does not fit into 1 MiB
  EXPECT_EQ(ValidateHello(h, c, 1 << 20).code(), StatusCode::kInvalidArgument);
}

// A LearnerService on a real port, with a fake "trainer" that publishes weights.
class ServiceTest : public ::testing::Test {
 protected:
  void SetUp() override {
    ServiceOptions so;
    so.config = SmallConfig();
    so.run_id = "test-run";
    so.queue_capacity = 2;
    service_ = std::make_unique<LearnerService>(so);
    PolicyWeights w;
    w.version = 0;
    w.agents[0].push_back({"w", {2}, {1.0f, 2.0f}});
    service_->PublishWeights(w);
    server_ = StartServer(service_.get(), "127.0.0.1:0", 1, &port_);
    ASSERT_TRUE(server_);
    grpc::ChannelArguments args;
    args.SetMaxSendMessageSize(8 << 20);  // so that the server's own limit is what refuses
    channel_ = grpc::CreateCustomChannel("127.0.0.1:" + std::to_string(port_),
                                         grpc::InsecureChannelCredentials(), args);
    stub_ = v1::Learner::NewStub(channel_);
  }
  void TearDown() override {
    server_->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(200));
    server_->Wait();
  }

  grpc::Status Hello(uint32_t version, int envs, v1::HelloReply* reply) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    v1::HelloRequest req;
    req.set_protocol_version(version);
    req.set_num_envs(envs);
    req.set_actor_name("test");
    return stub_->Hello(&ctx, req, reply);
  }

  // Opens a session, reads the first weights, sends `msgs`, closes; returns the final status.
  grpc::Status SendSession(const std::vector<v1::RolloutFragment>& msgs, int64_t* first_version) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    auto stream = stub_->Session(&ctx);
    v1::LearnerMessage in;
    if (stream->Read(&in) && in.has_weights() && first_version)
      *first_version = in.weights().version();
    for (const auto& m : msgs) {
      if (!stream->Write(m)) break;
    }
    stream->WritesDone();
    while (stream->Read(&in)) {
    }
    return stream->Finish();
  }

  std::unique_ptr<LearnerService> service_;
  std::unique_ptr<grpc::Server> server_;
  int port_ = 0;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Learner::Stub> stub_;
};

TEST_F(ServiceTest, HelloSendsConfigAndShapes) {
  v1::HelloReply r;
  ASSERT_TRUE(Hello(wire::kProtocolVersion, 4, &r).ok());
  EXPECT_EQ(r.run_id(), "test-run");
  EXPECT_EQ(r.shapes().num_envs(), 4);
  EXPECT_EQ(r.shapes().fragment_length(), 8);
  ASSERT_EQ(r.shapes().obs_dim_size(), 2);
  EXPECT_EQ(r.shapes().obs_dim(0), 6);
  EXPECT_EQ(r.shapes().obs_dim(1), 4);
  Result<Config> c = LoadConfigFromString(r.config_yaml());
  ASSERT_TRUE(c.ok()) << c.status().message();
  EXPECT_EQ(c->train.fragment_length, 8);
  EXPECT_EQ(r.max_message_mb(), 1);
}

TEST_F(ServiceTest, RefusesWrongProtocolVersion) {
  v1::HelloReply r;
  const grpc::Status st = Hello(wire::kProtocolVersion + 41, 4, &r);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(st.error_message().find("protocol version 42"), std::string::npos)
      << st.error_message();
  EXPECT_EQ(service_->counters().hellos_refused.load(), 1);
}

TEST_F(ServiceTest, AcceptsGoodFragmentsThenRefusesBadOnesAndStaysUp) {
  v1::HelloReply r;
  ASSERT_TRUE(Hello(wire::kProtocolVersion, 4, &r).ok());
  const std::string id = r.actor_id();
  int64_t v = -1;
  EXPECT_TRUE(SendSession({MakeMsg(id, 4, 8, 0, 0)}, &v).ok());
  EXPECT_EQ(v, 0);
  QueuedFragment q;
  ASSERT_TRUE(service_->PopFragment(&q, std::chrono::seconds(5)));
  EXPECT_EQ(q.actor_id, id);
  EXPECT_EQ(q.fragment.env_steps(), 32);

  // Unknown actor.
  grpc::Status st = SendSession({MakeMsg("actor-999", 4, 8, 0)}, nullptr);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
  EXPECT_NE(st.error_message().find("unknown actor id 'actor-999'"), std::string::npos);
  // NaN.
  v1::RolloutFragment nan = MakeMsg(id, 4, 8, 0);
  nan.mutable_agents(0)->set_obs(5, std::numeric_limits<float>::infinity());
  st = SendSession({nan}, nullptr);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("observer.obs[5] is not finite"), std::string::npos)
      << st.error_message();
  // Wrong shapes: 3 envs where 4 were announced.
  st = SendSession({MakeMsg(id, 3, 8, 0)}, nullptr);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(st.error_message().find("shape 8 steps x 3 envs"), std::string::npos)
      << st.error_message();
  // Oversized: over the server's 1 MiB limit, refused by gRPC before it is parsed.
  st = SendSession({MakeMsg(id, 4, 8000, 0)}, nullptr);
  EXPECT_EQ(st.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << st.error_message();
  // Hello for fragments that could never fit.
  EXPECT_EQ(Hello(wire::kProtocolVersion, 60000, &r).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);

  EXPECT_EQ(service_->counters().fragments_refused.load(), 3);
  EXPECT_EQ(service_->counters().refused_failed_precondition.load(), 1);
  EXPECT_EQ(service_->counters().refused_invalid_argument.load(), 3);  // 2 fragments + 1 hello
  EXPECT_EQ(service_->QueueSize(), 0u);  // nothing bad reached the queue

  // Still serving.
  EXPECT_TRUE(SendSession({MakeMsg(id, 4, 8, 0, 0), MakeMsg(id, 4, 8, 0, 1)}, nullptr).ok());
  EXPECT_EQ(service_->counters().fragments_received.load(), 3);
}

TEST_F(ServiceTest, FullQueueStopsReadingUntilSpaceAndWeightsReachSessions) {
  v1::HelloReply r;
  ASSERT_TRUE(Hello(wire::kProtocolVersion, 4, &r).ok());
  grpc::ClientContext ctx;
  auto stream = stub_->Session(&ctx);
  v1::LearnerMessage in;
  ASSERT_TRUE(stream->Read(&in));
  ASSERT_TRUE(in.has_weights());
  for (uint64_t i = 0; i < 5; ++i) ASSERT_TRUE(stream->Write(MakeMsg(r.actor_id(), 4, 8, 0, i)));
  // Capacity 2: two queued, one pending in the reactor (it waits: backpressure), the rest in
  // flight; the queue never holds more.
  EXPECT_TRUE(testproc::WaitUntil(
      [&] {
        return service_->QueueSize() == 2u && service_->counters().backpressure_waits.load() >= 1;
      },
      30));
  EXPECT_EQ(service_->QueueSize(), 2u);
  EXPECT_GE(service_->counters().backpressure_waits.load(), 1);
  QueuedFragment q;
  for (int i = 0; i < 5; ++i) {
    ASSERT_TRUE(service_->PopFragment(&q, std::chrono::seconds(5))) << i;
    EXPECT_EQ(q.sequence, static_cast<uint64_t>(i));
  }
  PolicyWeights w;
  w.version = 1;
  service_->PublishWeights(w);
  int64_t acked = -1;
  auto read_skipping_acks = [&] {
    while (stream->Read(&in)) {
      if (!in.has_ack()) return true;
      EXPECT_GT(static_cast<int64_t>(in.ack().sequence()), acked);
      acked = static_cast<int64_t>(in.ack().sequence());
    }
    return false;
  };
  ASSERT_TRUE(read_skipping_acks());
  EXPECT_EQ(in.weights().version(), 1);
  service_->Ack(r.actor_id(), 4);
  while (acked < 4 && stream->Read(&in)) {
    if (in.has_ack()) acked = static_cast<int64_t>(in.ack().sequence());
  }
  EXPECT_EQ(acked, 4);
  service_->BeginStop("test over");
  ASSERT_TRUE(read_skipping_acks());
  EXPECT_TRUE(in.has_stop());
  EXPECT_EQ(in.stop().reason(), "test over");
  stream->WritesDone();
  while (stream->Read(&in)) {
  }
  EXPECT_TRUE(stream->Finish().ok());
}

}  // namespace
}  // namespace cotrain::server
