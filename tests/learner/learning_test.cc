// Learning: the observer against a fixed random (untrained Gaussian) target gains return clearly.
#include <gtest/gtest.h>

#include "actor/sampler.h"
#include "common/nn/torch_policy.h"
#include "common/nn/weights.h"
#include "common/policy/evaluate.h"
#include "learner/ppo.h"

namespace cotrain {
namespace {

TEST(Learning, ObserverAgainstRandomTargetImproves) {
  Config cfg;
  cfg.env.t_max = 300.0;  // 150-step episodes keep the test short
  cfg.train.fragment_length = 64;
  cfg.ppo.num_sgd_iter = 6;
  cfg.ppo.sgd_minibatch_size = 512;
  cfg.ppo.lr = 1e-3;
  cfg.ppo.lambda = 0.95;
  cfg.ppo.vf_clip_param = 1e4;
  torch::manual_seed(1);
  Sampler sampler(cfg, 32, 1);
  AgentLearner learner(AgentId::kObserver, cfg);
  const std::vector<NamedTensor> target = ModuleToNamedTensors(*sampler.policy(AgentId::kTarget));
  RandomPolicy random_target(AgentId::kTarget);
  auto eval = [&] {
    ModulePolicy obs(learner.model()->pi, AgentId::kObserver, "learner");
    return Evaluate(obs, random_target, cfg.env, 64, 12345, 16).observer_return.mean;
  };
  const double before = eval();
  Rng rng(2);
  Fragment frag;
  for (int it = 0; it < 40; ++it) {
    PolicyWeights w;
    w.version = it;
    w.agents[0] = ModuleToNamedTensors(*learner.model()->pi);
    w.agents[1] = target;
    ASSERT_TRUE(sampler.SetWeights(w).ok());
    sampler.Sample(&frag);
    learner.Train({&frag.agents[0]}, cfg.ppo.lr, rng);
  }
  const double after = eval();
  std::printf("observer return over 150 steps: before %.1f, after %.1f\n", before, after);
  EXPECT_GT(after, before + 15.0);
}

}  // namespace
}  // namespace cotrain
