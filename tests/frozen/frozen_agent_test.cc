// Frozen agents: a frozen agent acts with its fixed policy in the Sampler, ignores the
// weights it is sent, and is never updated by CoTrainer; the other agent trains as usual.
#include <gtest/gtest.h>

#include <filesystem>

#include "actor/sampler.h"
#include "common/nn/frozen_policy.h"
#include "common/nn/torch_policy.h"
#include "common/nn/weights.h"
#include "learner/co_trainer.h"
#include "tests/testing/configs.h"

namespace cotrain {
namespace {

namespace fs = std::filesystem;

Config SmallConfig() {
  Config cfg = testing::SmallTrainingConfig(5, 32, 256);
  cfg.ppo.lr = 1e-2;
  return cfg;
}

std::vector<float> Flat(const CoTrainer& t, AgentId a) {
  const torch::Tensor p = t.learner(a).flat_params().detach().contiguous();
  return std::vector<float>(p.data_ptr<float>(), p.data_ptr<float>() + p.numel());
}

// Perturbs every weight of one agent by `delta`.
PolicyWeights Perturbed(PolicyWeights w, AgentId a, float delta) {
  for (NamedTensor& t : w.agents[static_cast<int>(a)]) {
    for (float& x : t.data) x += delta;
  }
  return w;
}

TEST(FrozenAgent, SamplerActsWithTheFrozenPolicyAndIgnoresItsWeights) {
  Config cfg = SmallConfig();
  cfg.frozen.observer = "p";
  CoTrainer trainer(cfg);
  Sampler a(cfg, 4, 3), b(cfg, 4, 3);
  ASSERT_TRUE(a.init_status().ok()) << a.init_status().message();
  EXPECT_TRUE(a.frozen(AgentId::kObserver));
  EXPECT_FALSE(a.frozen(AgentId::kTarget));
  const PolicyWeights w = trainer.Weights();
  ASSERT_TRUE(a.SetWeights(w).ok());
  ASSERT_TRUE(b.SetWeights(Perturbed(w, AgentId::kObserver, 0.5f)).ok());
  Fragment fa, fb;
  a.Sample(&fa);
  b.Sample(&fb);
  // Different observer weights, same observer actions (the P-controller's, within [-1, 1]).
  EXPECT_EQ(fa.agents[0].actions, fb.agents[0].actions);
  EXPECT_EQ(fa.agents[1].obs, fb.agents[1].obs);
  for (size_t i = 0; i < fa.agents[0].actions.size(); ++i) {
    ASSERT_LE(std::abs(fa.agents[0].actions[i]), 1.0f);
    EXPECT_EQ(fa.agents[0].mean[i], fa.agents[0].actions[i]);
    EXPECT_EQ(fa.agents[0].log_std[i], 0.0f);
  }
  // Control: without the freeze the same perturbation changes the observer's actions.
  Config free_cfg = SmallConfig();
  Sampler c(free_cfg, 4, 3), d(free_cfg, 4, 3);
  ASSERT_TRUE(c.SetWeights(w).ok());
  ASSERT_TRUE(d.SetWeights(Perturbed(w, AgentId::kObserver, 0.5f)).ok());
  Fragment fc, fd;
  c.Sample(&fc);
  d.Sample(&fd);
  EXPECT_NE(fc.agents[0].actions, fd.agents[0].actions);
}

TEST(FrozenAgent, TrainerNeverUpdatesTheFrozenAgent) {
  for (AgentId frozen : {AgentId::kObserver, AgentId::kTarget}) {
    Config cfg = SmallConfig();
    (frozen == AgentId::kObserver ? cfg.frozen.observer : cfg.frozen.target) = "random";
    const AgentId trained = frozen == AgentId::kObserver ? AgentId::kTarget : AgentId::kObserver;
    CoTrainer trainer(cfg);
    Sampler sampler(cfg, 8, 1);
    ASSERT_TRUE(sampler.init_status().ok());
    const std::vector<float> frozen0 = Flat(trainer, frozen), trained0 = Flat(trainer, trained);
    for (int it = 0; it < 3; ++it) {
      ASSERT_TRUE(sampler.SetWeights(trainer.Weights()).ok());
      std::vector<Fragment> batch(1);
      sampler.Sample(&batch[0]);
      const TrainReport r = trainer.Train(batch);
      EXPECT_EQ(r.agents[static_cast<int>(frozen)].grad_norm, 0.0) << AgentName(frozen);
      EXPECT_GT(r.agents[static_cast<int>(trained)].grad_norm, 0.0) << AgentName(trained);
    }
    EXPECT_EQ(Flat(trainer, frozen), frozen0) << AgentName(frozen) << " frozen";
    EXPECT_NE(Flat(trainer, trained), trained0) << AgentName(trained) << " trains";
    EXPECT_EQ(trainer.version(), 3);
  }
}

TEST(FrozenAgent, FrozenCheckpointPolicyOutputsStayFixedDuringTraining) {
  // Freeze the observer to a checkpoint: its outputs on fixed inputs are the same before and
  // after the target trained against it, and the checkpoint files are not touched.
  RegisterTorchPolicies();
  const fs::path run = fs::temp_directory_path() / ("cotrain_frozen_" + std::to_string(::getpid()));
  fs::remove_all(run);
  {
    CoTrainer source(SmallConfig());
    ASSERT_TRUE(source.SaveCheckpoint(run.string()).ok());
  }
  Config cfg = SmallConfig();
  cfg.frozen.observer = "ckpt:" + run.string();
  ASSERT_TRUE(CheckFrozenAgents(cfg).ok());
  auto before = MakePolicy(cfg.frozen.observer, AgentId::kObserver, cfg);
  ASSERT_TRUE(before.ok());
  std::vector<float> probe(8 * kObserverObsDim);
  for (size_t i = 0; i < probe.size(); ++i) probe[i] = std::sin(0.37f * static_cast<float>(i));
  std::vector<Rng> rngs(8);
  std::vector<double> bearing(8, 0.1);
  ActInput in{8, probe.data(), bearing.data(), rngs.data()};
  std::vector<float> out_before(8), out_after(8);
  (*before)->Act(in, out_before.data());

  CoTrainer trainer(cfg);
  Sampler sampler(cfg, 8, 2);
  ASSERT_TRUE(sampler.init_status().ok()) << sampler.init_status().message();
  const std::vector<float> target0 = Flat(trainer, AgentId::kTarget);
  for (int it = 0; it < 2; ++it) {
    ASSERT_TRUE(sampler.SetWeights(trainer.Weights()).ok());
    std::vector<Fragment> batch(1);
    sampler.Sample(&batch[0]);
    trainer.Train(batch);
  }
  EXPECT_NE(Flat(trainer, AgentId::kTarget), target0);
  auto after = MakePolicy(cfg.frozen.observer, AgentId::kObserver, cfg);
  ASSERT_TRUE(after.ok());
  (*after)->Act(in, out_after.data());
  EXPECT_EQ(out_before, out_after);
  // Export writes only the trained agent.
  const fs::path exp = run / "export_test";
  ASSERT_TRUE(trainer.Export(exp.string()).ok());
  EXPECT_TRUE(fs::exists(exp / "target.pt"));
  EXPECT_FALSE(fs::exists(exp / "observer.pt"));
  fs::remove_all(run);
}

TEST(FrozenAgent, UnloadableSpecIsAnErrorNamingKeyAndSpec) {
  Config cfg = SmallConfig();
  cfg.frozen.target = "ts:/nonexistent/target.pt";
  const Status st = CheckFrozenAgents(cfg);
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.message().find("frozen.target = 'ts:/nonexistent/target.pt'"), std::string::npos)
      << st.message();
  Sampler s(cfg, 2, 1);
  ASSERT_FALSE(s.init_status().ok());
  EXPECT_NE(s.init_status().message().find("frozen.target"), std::string::npos);
  Config ok = SmallConfig();
  EXPECT_TRUE(CheckFrozenAgents(ok).ok());
  EXPECT_FALSE(IsFrozen(ok, AgentId::kObserver));
}

}  // namespace
}  // namespace cotrain
