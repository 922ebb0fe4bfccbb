// Learning-health warnings and the metrics columns that carry the same signals.
#include "learner/learning_health.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "actor/sampler.h"
#include "learner/co_trainer.h"
#include "learner/metrics.h"
#include "tests/testing/configs.h"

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

Config AboveTheCap() {
  Config c;
  c.model.free_log_std = true;
  c.model.init_log_std = 0.0;
  c.model.log_std_max = -0.5;
  return c;
}

// A free log-std that starts above its cap can never be learned: one warning at the start names
// both keys and how to say "a fixed std"; the cap warning of every 20 iterations is then not given.
TEST(LearningHealth, AFreeLogStdThatStartsAboveItsCapIsNamedOnceBeforeTraining) {
  const Config above = AboveTheCap();
  const std::string w = LearningHealth::FrozenLogStdWarning(above.model);
  EXPECT_THAT(w, ::testing::HasSubstr("model.init_log_std 0 is above model.log_std_max -0.5"));
  EXPECT_THAT(w, ::testing::HasSubstr("exp(-0.5) = 0.607"));
  EXPECT_THAT(w, ::testing::HasSubstr("model.learn_log_std: false and model.init_log_std: -0.5"));
  ModelConfig at_cap = above.model, fixed = above.model, state_dependent = above.model;
  at_cap.init_log_std = -0.5;  // clamp_max passes the gradient at the cap: it can move down
  fixed.learn_log_std = false;
  state_dependent.free_log_std = false;  // an MLP output, free to move below the cap per state
  for (const ModelConfig& m : {at_cap, fixed, state_dependent}) {
    EXPECT_EQ(LearningHealth::FrozenLogStdWarning(m), "");
  }
  LearningHealth health(above);
  AgentTrainStats s[kNumAgents];
  s[0].explained_var = s[1].explained_var = 0.5;
  s[0].std_capped = s[1].std_capped = 1.0;
  const bool trained[kNumAgents] = {true, true};
  for (int it = 1; it <= 30; ++it) EXPECT_TRUE(health.Update(it, s, trained).empty());
}

// What the warning says, checked: such a run trains exactly the weights of the fixed std it names
// (learn_log_std false, init at the cap), with the hand-derived and with the autograd update, and
// its log-std parameter ends where it started.
TEST(LearningHealth, AFreeLogStdAboveItsCapTrainsTheSameBitsAsTheFixedStdItNames) {
  for (const bool fused : {true, false}) {
    Config above = AboveTheCap();
    const Config small = testing::SmallTrainingConfig(5, 64, 512);
    above.seed = small.seed;
    above.model.hidden = small.model.hidden;
    above.model.vf_hidden = small.model.vf_hidden;
    above.train = small.train;
    above.train.num_threads = 1;
    above.ppo = small.ppo;
    above.ppo.fused_update = fused;
    Config fixed = above;
    fixed.model.learn_log_std = false;
    fixed.model.init_log_std = -0.5;
    CoTrainer a(above), b(fixed), untrained(above);
    Sampler sa(above, 8, 1), sb(fixed, 8, 1);
    ASSERT_TRUE(sa.init_status().ok() && sb.init_status().ok());
    for (int it = 0; it < 3; ++it) {
      ASSERT_TRUE(sa.SetWeights(a.Weights()).ok());
      ASSERT_TRUE(sb.SetWeights(b.Weights()).ok());
      std::vector<Fragment> fa(1), fb(1);
      sa.Sample(&fa[0]);
      sb.Sample(&fb[0]);
      ASSERT_TRUE(a.Train(fa).status.ok());
      ASSERT_TRUE(b.Train(fb).status.ok());
    }
    for (AgentId id : {AgentId::kObserver, AgentId::kTarget}) {
      const auto pa = a.learner(id).model()->named_parameters();
      const auto pb = b.learner(id).model()->named_parameters();
      ASSERT_EQ(pa.size(), pb.size());
      const auto p0 = untrained.learner(id).model()->named_parameters();
      int compared = 0, moved = 0;
      for (const auto& item : pa) {
        const torch::Tensor x = item.value(), y = pb[item.key()];
        if (item.key() == "pi.log_std") {
          EXPECT_EQ(x.item<float>(), 0.0f) << "fused " << fused << ": it never moves";
          EXPECT_EQ(y.item<float>(), -0.5f);
          continue;
        }
        EXPECT_TRUE(torch::equal(x, y))
            << "fused " << fused << ", " << AgentName(id) << " " << item.key();
        ++compared;
        moved += torch::equal(x, p0[item.key()]) ? 0 : 1;
      }
      EXPECT_GT(compared, 6);
      EXPECT_GT(moved, 0) << "fused " << fused << ": the " << AgentName(id) << " trained nothing";
    }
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

std::string ReadAll(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

MetricsRow RowWithLayers(int64_t iteration) {
  MetricsRow row;
  row.iteration = iteration;
  for (auto& a : row.agents) {
    a.pi_saturation = {0.1, 0.2};
    a.vf_saturation = {0.3, 0.4};
  }
  return row;
}

// A resume appends under the file's header only when it is this build's; a file begun with other
// columns is moved aside whole, never appended to.
TEST(Metrics, AResumeKeepsAMatchingFileAndMovesAsideOneWithOtherColumns) {
  const std::filesystem::path dir =
      std::filesystem::temp_directory_path() / ("cotrain_metrics_cols_" + std::to_string(getpid()));
  std::filesystem::remove_all(dir);
  {
    MetricsWriter w;
    ASSERT_TRUE(w.Open(dir.string()).ok());
    ASSERT_TRUE(w.Append(RowWithLayers(1)).ok());
    EXPECT_EQ(w.TakeNotice(), "");
  }
  const std::string header = MetricsWriter::Header(RowWithLayers(1));
  {  // the same columns, and a first row without measurements: appended, no notice
    MetricsWriter w;
    ASSERT_TRUE(w.Open(dir.string()).ok());
    MetricsRow empty;
    empty.iteration = 2;
    ASSERT_TRUE(w.Append(empty).ok());
    EXPECT_EQ(w.TakeNotice(), "");
  }
  std::string text = ReadAll(dir / "metrics.csv");
  EXPECT_EQ(text.rfind(header + "\n", 0), 0u);
  EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 3) << text;
  EXPECT_FALSE(std::filesystem::exists(dir / "metrics.old-columns-1.csv"));

  // An older build's file: one column fewer.
  const std::string old = "iteration,env_steps\n1,4096\n2,8192\n";
  for (int k = 1; k <= 2; ++k) {
    {
      std::ofstream out(dir / "metrics.csv", std::ios::trunc);
      out << old;
    }
    MetricsWriter w;
    ASSERT_TRUE(w.Open(dir.string()).ok());
    ASSERT_TRUE(w.Append(RowWithLayers(3)).ok());
    const std::string aside = "metrics.old-columns-" + std::to_string(k) + ".csv";
    EXPECT_THAT(w.TakeNotice(), ::testing::HasSubstr(aside));
    EXPECT_EQ(w.TakeNotice(), "");
    EXPECT_EQ(ReadAll(dir / aside), old);
    ASSERT_TRUE(w.Append(RowWithLayers(4)).ok());
    text = ReadAll(dir / "metrics.csv");
    EXPECT_EQ(text.rfind(header + "\n", 0), 0u) << text;
    EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 3) << text;
  }
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace cotrain
