// LearnerMetrics (learner/metrics.h): the learner's metrics from the metrics rows: counters of
// totals that never go back, histograms of the per-iteration times, per-agent gauges with the
// agent label, the columns exported elsewhere left out, and the NaN rule (a gauge never keeps an
// older row's value; the evaluation's gauges keep the latest evaluation; the pool's metrics only
// with the pool).
#include <gtest/gtest.h>

#include <cmath>
#include <sstream>
#include <string>

#include "learner/metrics.h"
#include "tests/testing/exposition.h"

namespace cotrain {
namespace {

double Value(const std::string& text, const std::string& name_and_labels) {
  return testing::SeriesValue(text, name_and_labels);
}

bool Present(const std::string& text, const std::string& name) {
  return text.find("\n" + name + " ") != std::string::npos ||
         text.find("\n" + name + "{") != std::string::npos;
}

// A row as TrainingDriver::Row and AddPoolColumns make it (pool off unless `pool`).
MetricsRow Row(int64_t iteration, bool pool, double eval_return) {
  const double nan = std::nan("");
  MetricsRow row;
  row.iteration = iteration;
  row.env_steps = iteration * 1000;
  row.total_steps = 100000;
  row.version = iteration;
  row.episodes = iteration * 3;
  row.observer_return = 12.5;
  row.target_return = -12.5;
  row.episode_length = 400;
  row.ospa = 30;
  row.train_seconds = 0.2;
  for (int a = 0; a < kNumAgents; ++a) {
    row.agents[a].kl = 0.01 * (a + 1);
    row.agents[a].explained_var = 0.5;
  }
  row.extra = {{"lr", 3e-4},
               {"ranks", 1},
               {"allreduce_seconds", 0},
               {"wait_seconds", 0.05},
               {"sampled_sps", 5000},
               {"lag_mean", 0.5},
               {"lag_max", 1},
               {"dropped_fragments", static_cast<double>(iteration)},
               {"dropped_steps", 64.0 * static_cast<double>(iteration)},
               {"refused", 0},
               {"sessions", 1},
               {"sessions_lost", 0},
               {"queue", 2},
               {"checkpoint_failures", 0},
               {"pool_episodes", pool ? 7.0 * static_cast<double>(iteration) : nan},
               {"pool_snapshots", pool ? 4 : nan},
               {"observer_rows", pool ? 800 : nan},
               {"target_rows", pool ? 600 : nan},
               {"observer_explained_var_latest", pool ? 0.25 : nan},
               {"target_explained_var_latest", pool ? 0.5 : nan}};
  if (pool) {
    row.extra.emplace_back("vs_target_0_p_return", 3.5);
    row.fixed_member_returns.push_back({"vs_target_0_p_return", "target", 0, "p", 3.5});
  }
  for (const char* k : {"cotrained", "p", "random"}) {
    row.extra.emplace_back(std::string("eval_") + k + "_return", eval_return);
    row.extra.emplace_back(std::string("eval_") + k + "_ospa", eval_return * 2);
  }
  return row;
}

class LearnerMetricsTest : public ::testing::Test {
 protected:
  std::string Text() const { return ExpositionText({registry_}); }
  std::shared_ptr<prometheus::Registry> registry_ = std::make_shared<prometheus::Registry>();
  LearnerMetrics metrics_{registry_.get()};
};

TEST_F(LearnerMetricsTest, BeforeTheFirstRowTheCountersAreZero) {
  const std::string t = Text();
  EXPECT_EQ(Value(t, "cotrain_learner_iterations_total"), 0) << t;
  EXPECT_EQ(Value(t, "cotrain_learner_update_seconds_count"), 0) << t;
}

TEST_F(LearnerMetricsTest, CountersHistogramsAndAgentGauges) {
  metrics_.Publish(Row(1, false, 100));
  metrics_.Publish(Row(2, false, std::nan("")));
  const std::string t = Text();
  EXPECT_EQ(Value(t, "cotrain_learner_iterations_total"), 2) << t;
  EXPECT_EQ(Value(t, "cotrain_learner_env_steps_trained_total"), 2000);
  EXPECT_EQ(Value(t, "cotrain_learner_episodes_total"), 6);
  EXPECT_EQ(Value(t, "cotrain_learner_dropped_fragments_total"), 2);
  EXPECT_EQ(Value(t, "cotrain_learner_dropped_env_steps_total"), 128);
  EXPECT_EQ(Value(t, "cotrain_learner_checkpoint_failures_total"), 0);
  EXPECT_EQ(Value(t, "cotrain_learner_update_seconds_count"), 2);
  EXPECT_DOUBLE_EQ(Value(t, "cotrain_learner_update_seconds_sum"), 0.4);
  EXPECT_EQ(Value(t, "cotrain_learner_update_seconds_bucket{le=\"0.25\"}"), 2);
  EXPECT_EQ(Value(t, "cotrain_learner_update_seconds_bucket{le=\"0.1\"}"), 0);
  EXPECT_EQ(Value(t, "cotrain_learner_batch_wait_seconds_count"), 2);
  EXPECT_FALSE(Present(t, "cotrain_learner_allreduce_seconds_count"))
      << "one learner: no all-reduce to time";
  EXPECT_EQ(Value(t, "cotrain_learner_kl{agent=\"observer\"}"), 0.01);
  EXPECT_EQ(Value(t, "cotrain_learner_kl{agent=\"target\"}"), 0.02);
  EXPECT_EQ(Value(t, "cotrain_learner_episode_return{agent=\"target\"}"), -12.5);
  EXPECT_EQ(Value(t, "cotrain_learner_learning_rate"), 3e-4);
  EXPECT_EQ(Value(t, "cotrain_learner_policy_lag_max"), 1);
  // Exported elsewhere: ranks by the info metric, the service's figures at scrape time.
  for (const char* gone :
       {"cotrain_learner_ranks", "cotrain_learner_sampled_sps", "cotrain_learner_refused",
        "cotrain_learner_sessions", "cotrain_learner_sessions_lost", "cotrain_learner_queue",
        "cotrain_learner_trained_steps_per_second", "cotrain_learner_dropped_fragments",
        "cotrain_learner_lr"}) {
    EXPECT_FALSE(Present(t, gone)) << gone << " is exported:\n" << t;
  }
  // The pool is off: none of its metrics.
  EXPECT_EQ(t.find("pool"), std::string::npos) << t;
  EXPECT_EQ(t.find("rows"), std::string::npos) << t;
  // Every counter's name ends in _total.
  std::istringstream in(t);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind("# TYPE ", 0) == 0 && line.size() > 8 &&
        line.compare(line.size() - 8, 8, " counter") == 0) {
      EXPECT_NE(line.find("_total counter"), std::string::npos) << line;
    }
  }
}

TEST_F(LearnerMetricsTest, TheNanRule) {
  MetricsRow first = Row(1, true, 100);
  metrics_.Publish(first);
  std::string t = Text();
  EXPECT_EQ(Value(t, "cotrain_learner_episode_return{agent=\"observer\"}"), 12.5);
  EXPECT_EQ(Value(t, "cotrain_learner_eval_return{observer=\"p\"}"), 100) << t;
  EXPECT_EQ(Value(t, "cotrain_learner_eval_ospa_meters{observer=\"random\"}"), 200) << t;
  EXPECT_EQ(Value(t, "cotrain_learner_eval_iteration"), 1);
  EXPECT_EQ(Value(t, "cotrain_learner_evaluations_total"), 1);
  EXPECT_EQ(
      Value(t, "cotrain_learner_fixed_member_return{agent=\"target\",member=\"0\",spec=\"p\"}"),
      3.5)
      << t;
  EXPECT_EQ(Value(t, "cotrain_learner_pool_episodes_total"), 7);
  EXPECT_EQ(Value(t, "cotrain_learner_agent_rows_trained_total{agent=\"target\"}"), 600);
  EXPECT_EQ(Value(t, "cotrain_learner_explained_variance_latest{agent=\"target\"}"), 0.5) << t;
  EXPECT_FALSE(Present(t, "cotrain_learner_target_explained_var_latest")) << "one metric, labelled";

  // The next row has no episode window, the member played no episode, and no evaluation ran.
  MetricsRow second = Row(2, true, std::nan(""));
  second.observer_return = second.target_return = std::nan("");
  second.fixed_member_returns[0].value = std::nan("");
  second.extra[20].second = std::nan("");
  second.episodes = 1;  // a total that went back (never, but a counter must not follow)
  metrics_.Publish(second);
  t = Text();
  EXPECT_TRUE(std::isnan(Value(t, "cotrain_learner_episode_return{agent=\"observer\"}"))) << t;
  EXPECT_TRUE(std::isnan(
      Value(t, "cotrain_learner_fixed_member_return{agent=\"target\",member=\"0\",spec=\"p\"}")))
      << t;
  EXPECT_EQ(Value(t, "cotrain_learner_eval_return{observer=\"p\"}"), 100)
      << "the latest evaluation";
  EXPECT_EQ(Value(t, "cotrain_learner_eval_iteration"), 1);
  EXPECT_EQ(Value(t, "cotrain_learner_evaluations_total"), 1);
  EXPECT_EQ(Value(t, "cotrain_learner_episodes_total"), 3) << "a counter never goes back";
  EXPECT_EQ(Value(t, "cotrain_learner_pool_episodes_total"), 14);
  EXPECT_EQ(Value(t, "cotrain_learner_agent_rows_trained_total{agent=\"target\"}"), 1200);
}

TEST_F(LearnerMetricsTest, RanksTimeTheirAllReduce) {
  MetricsRow row = Row(1, false, std::nan(""));
  row.extra[1].second = 2;     // ranks
  row.extra[2].second = 0.03;  // allreduce_seconds
  metrics_.Publish(row);
  const std::string t = Text();
  EXPECT_EQ(Value(t, "cotrain_learner_allreduce_seconds_count"), 1) << t;
  EXPECT_DOUBLE_EQ(Value(t, "cotrain_learner_allreduce_seconds_sum"), 0.03);
}

// In a process with LibTorch, OpenBLAS and glog loaded (this one), the static TLS is larger than
// civetweb's 100 KiB thread stacks: without metrics_exporter.cc's pthread_attr_setstacksize the
// server cannot start ("Cannot create threads").
TEST(MetricsServerInATorchProcessTest, Starts) {
  auto registry = std::make_shared<prometheus::Registry>();
  LearnerMetrics metrics(registry.get());
  Result<std::unique_ptr<MetricsServer>> server = MetricsServer::Start("127.0.0.1:0", {registry});
  ASSERT_TRUE(server.ok()) << server.status().ToString();
  EXPECT_GT(server.value()->port(), 0);
}

}  // namespace
}  // namespace cotrain
