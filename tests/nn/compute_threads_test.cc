// The compute threads as configured: OpenBLAS's own pool stopped, LibTorch's intra-op pool as
// given, and after an update of both agents on two agent threads no thread left but the main one.
#include "common/nn/compute_threads.h"

#include <gtest/gtest.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <string>
#include <thread>

namespace cotrain {
namespace {

struct ProbeResult {
  int threads = -1, blas = -2, intra = -1;
  double user_s = 0, system_s = 0;
};

ProbeResult RunProbe(const std::string& mode) {
  const char* bin = std::getenv("COTRAIN_BIN");
  const std::string exe =
      (std::filesystem::path(bin ? bin : "build/bin") / "compute_threads_probe").string();
  ProbeResult r;
  std::FILE* p = ::popen((exe + " " + mode).c_str(), "r");
  if (!p) return r;
  char line[256] = {0};
  if (std::fgets(line, sizeof line, p) != nullptr) {
    std::sscanf(line, "threads %d blas %d intra %d user_s %lf system_s %lf", &r.threads, &r.blas,
                &r.intra, &r.user_s, &r.system_s);
  }
  ::pclose(p);
  return r;
}

TEST(ComputeThreads, ThisTestProcessRunsOneBlasThreadAndOneIntraOpThread) {
  const ComputeThreadsInEffect now = CurrentComputeThreads();
  EXPECT_EQ(now.blas_threads, 1);  // Debian's LibTorch links OpenBLAS: -1 would mean it is gone
  EXPECT_EQ(now.intra_op_threads, 1);
}

TEST(ComputeThreads, LearnerSplitsItsBudgetOverTheTwoAgents) {
  EXPECT_EQ(LearnerIntraOpThreads(1), 1);
  EXPECT_EQ(LearnerIntraOpThreads(2), 1);
  EXPECT_EQ(LearnerIntraOpThreads(3), 1);
  EXPECT_EQ(LearnerIntraOpThreads(4), 2);
}

TEST(ComputeThreads, AnUpdateOnTwoAgentThreadsLeavesNoPoolThreadBehind) {
  const ProbeResult r = RunProbe("configured");
  ASSERT_GE(r.threads, 1) << "compute_threads_probe did not report";
  EXPECT_EQ(r.blas, 1);
  EXPECT_EQ(r.intra, 1);
  // The agent thread has been joined; an OpenBLAS worker or an OpenMP pool thread would remain.
  EXPECT_EQ(r.threads, 1);
  // Spinning pool threads show up as system time (measured before the fix: 34 s of 77 s user).
  EXPECT_LT(r.system_s, 0.25 * r.user_s + 0.2) << "user " << r.user_s << " s";
}

TEST(ComputeThreads, TheCheckSeesAPoolLeftAtItsDefault) {
  if (std::thread::hardware_concurrency() < 2) {
    GTEST_SKIP() << "one core: OpenBLAS starts no pool by default, nothing to tell apart";
  }
  const ProbeResult r = RunProbe("default");
  ASSERT_GE(r.threads, 1) << "compute_threads_probe did not report";
  EXPECT_GT(r.threads, 1) << "with OpenBLAS and LibTorch left as they load, their pools' threads "
                             "should be visible to the check above";
}

}  // namespace
}  // namespace cotrain
