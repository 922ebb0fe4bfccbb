#include "tools/trace.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <sstream>

namespace cotrain {
namespace {

std::vector<std::string> Split(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string cell;
  while (std::getline(ss, cell, ',')) out.push_back(cell);
  if (!line.empty() && line.back() == ',') out.push_back("");
  return out;
}

TEST(Trace, HeaderHasSpecColumnsInOrder) {
  const std::vector<std::string> spec = {
      "episode", "t",          "obs_x",     "obs_y",   "obs_phi",   "obs_omega", "tgt_x",  "tgt_y",
      "tgt_phi", "tgt_omega",  "measured",  "z_range", "z_bearing", "est_px",    "est_py", "est_vx",
      "est_vy",  "p00",        "p01",       "p02",     "p03",       "p11",       "p12",    "p13",
      "p22",     "p23",        "p33",       "entropy", "kappa",     "o_obs0",    "o_obs1", "o_obs2",
      "o_obs3",  "o_obs4",     "o_obs5",    "o_tgt0",  "o_tgt1",    "o_tgt2",    "o_tgt3", "r_obs",
      "r_tgt",   "terminated", "truncated", "a_obs",   "a_tgt"};
  EXPECT_EQ(Split(TraceHeader()), spec);
}

TEST(Trace, RowsHaveAllFieldsAndEpisodesMatchEvaluate) {
  const Config cfg;
  PControllerObserver po(1.0);
  RandomPolicy rt(AgentId::kTarget);
  std::stringstream out;
  const auto stats = WriteRolloutTrace(po, rt, cfg.env, 4, 11, out);
  ASSERT_EQ(stats.size(), 4u);
  std::string line;
  std::getline(out, line);
  EXPECT_EQ(line, TraceHeader());
  int rows = 0, last_t = -1, episode_rows = 0;
  double ret = 0.0;
  std::vector<double> returns;
  while (std::getline(out, line)) {
    const auto f = Split(line);
    ASSERT_EQ(f.size(), 45u) << line;
    const int t = std::stoi(f[1]);
    if (t == 0) {
      if (last_t >= 0) returns.push_back(ret);
      ret = 0.0;
      episode_rows = 0;
    } else {
      EXPECT_EQ(t, last_t + 1);
      ret += std::stod(f[39]);
    }
    EXPECT_EQ(f[10] == "1", !f[11].empty());
    last_t = t;
    ++rows;
    ++episode_rows;
  }
  returns.push_back(ret);
  ASSERT_EQ(returns.size(), 4u);
  // The same seed gives the same episodes in `cotrain eval`.
  const CellResult cell = Evaluate(po, rt, cfg.env, 4, 11, 3);
  for (int i = 0; i < 4; ++i) {
    EXPECT_NEAR(returns[i], stats[i].observer_return, 1e-9);
    EXPECT_EQ(stats[i].observer_return, cell.per_episode[i].observer_return);
    EXPECT_EQ(stats[i].length, cell.per_episode[i].length);
  }
  EXPECT_GT(rows, 4);
}

TEST(CrossPlay, JsonHasSpecFields) {
  CrossPlayCell c;
  c.observer = "p";
  c.target = "random";
  c.result.episodes = 3;
  c.result.observer_return = {80.0, 10.0};
  c.result.ospa = {470.0, 5.0};
  c.result.length_mean = 150.0;
  const std::string j = CrossPlayJson({c});
  EXPECT_THAT(j, ::testing::HasSubstr("\"cells\""));
  for (const char* key : {"observer", "target", "episodes", "return_mean", "return_2sigma",
                          "ospa_mean", "ospa_2sigma", "length_mean"}) {
    EXPECT_THAT(j, ::testing::HasSubstr(std::string("\"") + key + "\"")) << key;
  }
  const std::string md = CrossPlayMarkdown({c}, {"p"}, {"random"});
  EXPECT_THAT(md, ::testing::HasSubstr("| random | 80.00 ± 10.00 / 470.0 ± 5.0 |"));
}

}  // namespace
}  // namespace cotrain
