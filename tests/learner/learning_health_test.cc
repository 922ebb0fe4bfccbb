// Learning-health warnings and the metrics columns that carry the same signals.
#include "learner/learning_health.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

#include "learner/metrics.h"

namespace cotrain {
namespace {

TEST(LearningHealth, OneWarningWhenACriticStaysDeadForTwentyIterationsThenReArmed) {
  Config cfg;
  LearningHealth health(cfg);
  AgentTrainStats s[kNumAgents];
  const bool trained[kNumAgents] = {true, true};
  s[0].explained_var = 0.7;  // the observer's critic learns
  s[1].explained_var = -0.001;
  s[0].std_capped = s[1].std_capped = 0.0;
  int warnings = 0;
  for (int it = 1; it <= 45; ++it) {
    const auto w = health.Update(it, s, trained);
    if (it == LearningHealth::kPatienceIterations) {
      ASSERT_EQ(w.size(), 1u);
      EXPECT_THAT(w[0], ::testing::HasSubstr("target's critic"));
      EXPECT_THAT(w[0], ::testing::HasSubstr("20 iterations"));
    }
    warnings += static_cast<int>(w.size());
  }
  EXPECT_EQ(warnings, 1);
  s[1].explained_var = 0.3;  // recovers, then dies again: warned again after 20 more
  EXPECT_TRUE(health.Update(46, s, trained).empty());
  s[1].explained_var = 0.0;
  for (int it = 47; it < 47 + LearningHealth::kPatienceIterations - 1; ++it) {
    EXPECT_TRUE(health.Update(it, s, trained).empty());
  }
  EXPECT_EQ(health.Update(100, s, trained).size(), 1u);
}

TEST(LearningHealth, StdAtTheCapIsReportedOnlyWhenACapIsSetAndNeverForAFrozenAgent) {
  Config cfg;
  cfg.model.log_std_max = 0.0;
  AgentTrainStats s[kNumAgents];
  s[0].explained_var = s[1].explained_var = 0.5;
  s[0].std_capped = s[1].std_capped = 1.0;
  {
    LearningHealth health(cfg);
    const bool trained[kNumAgents] = {true, false};
    int n = 0;
    for (int it = 1; it <= 30; ++it) {
      for (const auto& w : health.Update(it, s, trained)) {
        EXPECT_THAT(w, ::testing::HasSubstr("observer's action std"));
        ++n;
      }
    }
    EXPECT_EQ(n, 1);
  }
  for (const bool fixed : {false, true}) {
    Config c = cfg;
    if (fixed) {
      c.model.free_log_std = true;  // a fixed std under the cap is a choice, not a symptom
      c.model.learn_log_std = false;
    } else {
      c.model.log_std_max = 1e9;  // no cap: nothing to sit at
    }
    LearningHealth health(c);
    const bool trained[kNumAgents] = {true, true};
    for (int it = 1; it <= 30; ++it) EXPECT_TRUE(health.Update(it, s, trained).empty());
  }
}

TEST(Metrics, HealthColumnsPerAgentAndLayerAndAFixedColumnCount) {
  MetricsRow row;
  row.agents[0].pi_saturation = {0.1, 0.2};
  row.agents[0].vf_saturation = {0.3, 0.4};
  row.agents[1].pi_saturation = {0.5, 0.6};
  row.agents[1].vf_saturation = {0.7, 0.8};
  row.agents[1].policy_std = 0.25;
  const std::string h = MetricsWriter::Header(row);
  for (const char* col : {"observer_pi_sat0", "observer_vf_sat1", "target_pi_sat1",
                          "target_vf_sat0", "target_policy_std", "target_std_capped",
                          "target_value_mean", "target_value_std", "observer_explained_var"}) {
    EXPECT_THAT(h, ::testing::HasSubstr(col));
  }
  const auto cells = [](const std::string& line) {
    return std::count(line.begin(), line.end(), ',') + 1;
  };
  EXPECT_EQ(cells(MetricsWriter::Csv(row)), cells(h));
  // A row without measurements (no samples of an agent) keeps the header's columns, as NaN.
  const std::array<std::pair<size_t, size_t>, kNumAgents> layers = {{{2, 2}, {2, 2}}};
  MetricsRow empty;
  const std::string line = MetricsWriter::Csv(empty, &layers);
  EXPECT_EQ(cells(line), cells(h));
  EXPECT_THAT(line, ::testing::HasSubstr("nan"));
  EXPECT_THAT(MetricsWriter::FormatProgress(row), ::testing::HasSubstr("std 0.25 sat 0.60/0.80"));
}

}  // namespace
}  // namespace cotrain
