// PeriodicEvaluator: columns on every row, NaN off the evaluation iterations, determinism,
// and the baseline columns equal common/policy Evaluate() of the same pairings.
#include "learner/eval/periodic_evaluator.h"

#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdio>

#include "common/nn/torch_policy.h"
#include "common/nn/weights.h"
#include "learner/co_trainer.h"

namespace cotrain {
namespace {

Config SmallConfig(int every) {
  Config c;
  c.model.hidden = {16, 16};
  c.model.vf_hidden = {16, 16};
  c.train.num_threads = 1;
  c.eval.every = every;
  c.eval.episodes = 4;
  c.eval.num_envs = 4;
  c.eval.seed = 77;
  return c;
}

std::vector<double> Values(const MetricsRow& row) {
  std::vector<double> v;
  for (const auto& [k, x] : row.extra) v.push_back(x);
  return v;
}

TEST(PeriodicEvaluator, ColumnsOnEveryRowNanOffIterations) {
  const Config cfg = SmallConfig(3);
  CoTrainer trainer(cfg);
  PeriodicEvaluator ev(cfg);
  EXPECT_TRUE(ev.enabled());
  for (int64_t it = 1; it <= 6; ++it) {
    MetricsRow row;
    row.extra = {{"lr", 0.001}};
    ASSERT_TRUE(ev.Update(it, ev.Due(it) ? trainer.Weights() : PolicyWeights{}, &row).ok());
    ASSERT_EQ(row.extra.size(), 7u);
    EXPECT_EQ(row.extra[0].first, "lr");
    for (size_t i = 0; i < 6; ++i) {
      EXPECT_EQ(row.extra[i + 1].first, PeriodicEvaluator::ColumnNames()[i]);
      if (it % 3 == 0) {
        EXPECT_TRUE(std::isfinite(row.extra[i + 1].second)) << it << " " << i;
      } else {
        EXPECT_TRUE(std::isnan(row.extra[i + 1].second)) << it << " " << i;
      }
    }
    EXPECT_EQ(ev.ProgressSuffix().empty(), it % 3 != 0) << ev.ProgressSuffix();
    // Same header on every row: the CSV stays rectangular.
    EXPECT_EQ(MetricsWriter::Header(row).find("eval_cotrained_return") != std::string::npos, true);
  }
  EXPECT_EQ(ev.evaluations(), 2);
  EXPECT_GT(ev.total_seconds(), 0.0);
  EXPECT_NE(ev.ProgressSuffix().find("eval R co"), std::string::npos);
  const std::vector<std::string> names = {"eval_cotrained_return", "eval_cotrained_ospa",
                                          "eval_p_return",         "eval_p_ospa",
                                          "eval_random_return",    "eval_random_ospa"};
  EXPECT_EQ(PeriodicEvaluator::ColumnNames(), names);
}

TEST(PeriodicEvaluator, OffStillWritesNanColumns) {
  const Config cfg = SmallConfig(0);
  PeriodicEvaluator ev(cfg);
  EXPECT_FALSE(ev.enabled());
  EXPECT_FALSE(ev.Due(0));
  EXPECT_FALSE(ev.Due(10));
  MetricsRow row;
  ASSERT_TRUE(ev.Update(10, PolicyWeights{}, &row).ok());
  ASSERT_EQ(row.extra.size(), 6u);
  for (const auto& [k, v] : row.extra) EXPECT_TRUE(std::isnan(v)) << k;
  EXPECT_EQ(ev.ProgressSuffix(), "");
  EXPECT_EQ(ev.evaluations(), 0);
}

TEST(PeriodicEvaluator, DeterministicAndMatchesEvaluate) {
  const Config cfg = SmallConfig(1);
  CoTrainer trainer(cfg);
  const PolicyWeights w = trainer.Weights();
  PeriodicEvaluator ev(cfg);
  MetricsRow a, b;
  ASSERT_TRUE(ev.Update(1, w, &a).ok());
  ASSERT_TRUE(ev.Update(2, w, &b).ok());
  EXPECT_EQ(Values(a), Values(b));  // bitwise: fixed seeds, deterministic actions

  // The same pairings played directly with common/policy Evaluate.
  ModulePolicy target(trainer.learner(AgentId::kTarget).model()->pi, AgentId::kTarget, "t");
  ModulePolicy observer(trainer.learner(AgentId::kObserver).model()->pi, AgentId::kObserver, "o");
  PControllerObserver p(cfg.baselines.k_observer);
  RandomPolicy random(AgentId::kObserver);
  const std::vector<CellResult> cells =
      EvaluateObservers({&observer, &p, &random}, target, cfg.env, 4, 77, 4);
  const CellResult &co = cells[0], &pc = cells[1], &rc = cells[2];
  const std::vector<double> v = Values(a);
  EXPECT_DOUBLE_EQ(v[0], co.observer_return.mean);
  EXPECT_DOUBLE_EQ(v[1], co.ospa.mean);
  EXPECT_DOUBLE_EQ(v[2], pc.observer_return.mean);
  EXPECT_DOUBLE_EQ(v[3], pc.ospa.mean);
  EXPECT_DOUBLE_EQ(v[4], rc.observer_return.mean);
  EXPECT_DOUBLE_EQ(v[5], rc.ospa.mean);
  // Each pairing alone: the target's batch is a third as tall, only the rounding may differ.
  const CellResult alone[3] = {Evaluate(observer, target, cfg.env, 4, 77, 4),
                               Evaluate(p, target, cfg.env, 4, 77, 4),
                               Evaluate(random, target, cfg.env, 4, 77, 4)};
  for (int i = 0; i < 3; ++i) {
    EXPECT_NEAR(v[2 * i], alone[i].observer_return.mean, 1e-3 * std::abs(v[2 * i]) + 1e-9) << i;
    EXPECT_NEAR(v[2 * i + 1], alone[i].ospa.mean, 1e-3 * std::abs(v[2 * i + 1])) << i;
  }
  // The number of parallel copies changes only the float rounding of the batched forward pass.
  Config c1 = cfg;
  c1.eval.num_envs = 1;
  PeriodicEvaluator ev1(c1);
  MetricsRow c;
  ASSERT_TRUE(ev1.Update(1, w, &c).ok());
  for (size_t i = 0; i < 6; ++i)
    EXPECT_NEAR(Values(a)[i], Values(c)[i], 1e-3 * std::abs(v[i])) << i;
}

TEST(PeriodicEvaluator, BadWeightsAreAnErrorWithNanColumns) {
  const Config cfg = SmallConfig(1);
  CoTrainer trainer(cfg);
  PolicyWeights w = trainer.Weights();
  w.agents[0].pop_back();
  PeriodicEvaluator ev(cfg);
  MetricsRow row;
  const Status st = ev.Update(1, w, &row);
  EXPECT_FALSE(st.ok());
  EXPECT_NE(st.message().find("observer"), std::string::npos) << st.message();
  ASSERT_EQ(row.extra.size(), 6u);
  for (const auto& [k, v] : row.extra) EXPECT_TRUE(std::isnan(v)) << k;
}

// One evaluation at the default settings (20 episodes per pairing, the default model) plays every
// episode of the three pairings; its cost is printed for docs/results.md (a figure, not a bound:
// speed belongs to benchmarks).
TEST(PeriodicEvaluator, RunsAtDefaults) {
  Config cfg;
  cfg.train.num_threads = 1;
  cfg.eval.every = 1;
  CoTrainer trainer(cfg);
  PeriodicEvaluator ev(cfg);
  Result<PeriodicEvalResult> r = ev.Run(trainer.Weights(), 1);
  ASSERT_TRUE(r.ok()) << r.status().message();
  const double steps =
      (r->cotrained.length_mean + r->p.length_mean + r->random.length_mean) * cfg.eval.episodes;
  std::printf(
      "[ cost    ] one evaluation, %d episodes x 3 pairings, %.0f env steps: %.3f s "
      "(%.0f steps/s)\n",
      cfg.eval.episodes, steps, r->seconds, steps / r->seconds);
  EXPECT_GE(steps, 3.0 * cfg.eval.episodes);  // every episode lasts at least one step
  EXPECT_GT(r->seconds, 0.0);
}

}  // namespace
}  // namespace cotrain
