// Runs the built `cotrain` binary (path from COTRAIN_BIN, set by CTest).
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

namespace {

struct RunResult {
  int code = 0;
  std::string out;
  std::string err;
};

std::string Bin() {
  const char* b = std::getenv("COTRAIN_BIN");
  return b ? std::string(b) + "/cotrain" : std::string("build/bin/cotrain");
}

RunResult Cotrain(const std::string& args) {
  // Per process: ctest runs the tests of this file as parallel processes.
  const std::string err_file =
      testing::TempDir() + "cotrain_cli_err_" + std::to_string(::getpid()) + ".txt";
  const std::string cmd = Bin() + " " + args + " 2>" + err_file;
  RunResult r;
  FILE* p = popen(cmd.c_str(), "r");
  std::array<char, 4096> buf;
  size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) r.out.append(buf.data(), n);
  const int status = pclose(p);
  r.code = WEXITSTATUS(status);
  std::ifstream e(err_file);
  r.err.assign(std::istreambuf_iterator<char>(e), {});
  return r;
}

TEST(CotrainCli, EvalJsonHasFourCellsAndIsDeterministic) {
  const std::string args =
      "eval --observer p,random --target p,random --episodes 30 --seed 1 --format json";
  const RunResult a = Cotrain(args);
  ASSERT_EQ(a.code, 0) << a.err;
  const RunResult b = Cotrain(args);
  EXPECT_EQ(a.out, b.out);
  const auto j = nlohmann::json::parse(a.out);
  ASSERT_EQ(j["cells"].size(), 4u);
  double p_vs_p = 0, r_vs_p = 0;
  for (const auto& c : j["cells"]) {
    EXPECT_EQ(c["episodes"], 30);
    EXPECT_GT(c["ospa_mean"].get<double>(), 0.0);
    EXPECT_LE(c["ospa_mean"].get<double>(), 500.0);
    if (c["target"] == "p" && c["observer"] == "p") p_vs_p = c["return_mean"];
    if (c["target"] == "p" && c["observer"] == "random") r_vs_p = c["return_mean"];
  }
  EXPECT_GT(p_vs_p, r_vs_p);
}

TEST(CotrainCli, EvalMarkdownTable) {
  const RunResult a = Cotrain("eval --observer p --target random --episodes 3 --seed 1");
  ASSERT_EQ(a.code, 0) << a.err;
  EXPECT_THAT(a.out, ::testing::HasSubstr("| target \\ observer | p |"));
  EXPECT_THAT(a.out, ::testing::HasSubstr("| random |"));
}

TEST(CotrainCli, BadArgumentsExitNonZeroWithOneLine) {
  for (const std::string args :
       {"eval --observer bogus --target p --episodes 3",
        "eval --observer p --target p --episodes 0",
        "eval --observer p --target p --config /nonexistent.yaml",
        "eval --observer p --target p --format xml", "eval --target p", "frobnicate",
        "rollout --observer p --target p --episodes 1 --trace /nonexistent/dir/t.csv"}) {
    const RunResult r = Cotrain(args);
    EXPECT_NE(r.code, 0) << args;
    EXPECT_FALSE(r.err.empty()) << args;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << args << ": " << r.err;
  }
}

TEST(CotrainCli, RolloutWritesTraceDeterministically) {
  const std::string t1 = testing::TempDir() + "cli_t1.csv", t2 = testing::TempDir() + "cli_t2.csv";
  ASSERT_EQ(Cotrain("rollout --observer p --target p --episodes 2 --seed 2 --trace " + t1).code, 0);
  ASSERT_EQ(Cotrain("rollout --observer p --target p --episodes 2 --seed 2 --trace " + t2).code, 0);
  std::ifstream a(t1), b(t2);
  const std::string sa((std::istreambuf_iterator<char>(a)), {});
  const std::string sb((std::istreambuf_iterator<char>(b)), {});
  EXPECT_GT(sa.size(), 1000u);
  EXPECT_EQ(sa, sb);
}

// `cotrain config --print`: without --config, configs/default.yaml's values (every key); with
// a file of a few keys, those over the default file; without --print, a one-line usage error.
TEST(CotrainCli, ConfigPrintShowsTheEffectiveConfig) {
  const RunResult def = Cotrain("config --print");
  ASSERT_EQ(def.code, 0) << def.err;
  const RunResult file = Cotrain("config --print --config configs/default.yaml");
  ASSERT_EQ(file.code, 0) << file.err;
  EXPECT_EQ(def.out, file.out);
  EXPECT_THAT(def.out, ::testing::HasSubstr("fixed_targets: [p, random]"));
  EXPECT_THAT(def.out, ::testing::HasSubstr("central_critic: true"));
  const std::string few =
      testing::TempDir() + "cotrain_cli_few_" + std::to_string(::getpid()) + ".yaml";
  std::ofstream(few) << "ppo:\n  num_epochs: 3\n";
  const RunResult over = Cotrain("config --print --config " + few);
  std::remove(few.c_str());
  ASSERT_EQ(over.code, 0) << over.err;
  EXPECT_THAT(over.out, ::testing::HasSubstr("num_sgd_iter: 3"));
  EXPECT_THAT(over.out, ::testing::HasSubstr("fixed_targets: [p, random]"));
  const RunResult none = Cotrain("config");
  EXPECT_EQ(none.code, 2);
  EXPECT_EQ(none.err, "cotrain config: error: nothing to do: give --print\n");
}

TEST(CotrainCli, BenchEnvReportsThroughput) {
  const RunResult r = Cotrain("bench env --seconds 0.2");
  ASSERT_EQ(r.code, 0) << r.err;
  EXPECT_THAT(r.out, ::testing::HasSubstr("env steps/s"));
}

}  // namespace
