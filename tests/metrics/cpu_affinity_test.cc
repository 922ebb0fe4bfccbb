// common/util/cpu_affinity.h: the CPU list's format, and that a thread restricted to one CPU
// runs there and can be given all of them back.
#include "common/util/cpu_affinity.h"

#include <gtest/gtest.h>
#include <sched.h>

#include <thread>

namespace cotrain {
namespace {

TEST(CpuAffinity, ListsAreRangesAndSingles) {
  EXPECT_EQ(FormatCpuList({}), "");
  EXPECT_EQ(FormatCpuList({3}), "3");
  EXPECT_EQ(FormatCpuList({0, 1}), "0-1");
  EXPECT_EQ(FormatCpuList({0, 1, 2, 3, 6}), "0-3,6");
  EXPECT_EQ(FormatCpuList({1, 3, 4, 5, 9, 10}), "1,3-5,9-10");
}

TEST(CpuAffinity, AThreadGivenOneCpuRunsThereAndGetsTheOthersBack) {
  const std::vector<int> all = AllowedCpus();
  ASSERT_FALSE(all.empty());
  // In a thread of its own, so that the test runner's thread keeps its CPUs whatever happens.
  std::thread t([&] {
    const int last = all.back();
    ASSERT_TRUE(SetThreadCpus(pthread_self(), {last}).ok());
    EXPECT_EQ(AllowedCpus(), std::vector<int>{last});
    EXPECT_EQ(sched_getcpu(), last);  // the kernel moves a thread off a CPU it may not use
    ASSERT_TRUE(SetThreadCpus(pthread_self(), all).ok());
    EXPECT_EQ(AllowedCpus(), all);
  });
  t.join();
  EXPECT_EQ(AllowedCpus(), all);
}

TEST(CpuAffinity, CpusOutsideTheRangeOrTheSetAreErrorsNamingThem) {
  const Status negative = SetThreadCpus(pthread_self(), {-1});
  EXPECT_EQ(negative.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(negative.message().find("CPU -1"), std::string::npos) << negative.message();
  EXPECT_EQ(SetThreadCpus(pthread_self(), {}).code(), StatusCode::kInvalidArgument);
  // A CPU below CPU_SETSIZE that this process may not use: the kernel refuses it.
  const std::vector<int> all = AllowedCpus();
  const int absent = all.back() + 1;
  if (absent < CPU_SETSIZE) {
    const Status refused = SetThreadCpus(pthread_self(), {absent});
    EXPECT_EQ(refused.code(), StatusCode::kInternal);
    EXPECT_NE(refused.message().find("CPUs " + std::to_string(absent)), std::string::npos)
        << refused.message();
  }
  EXPECT_EQ(AllowedCpus(), all);  // a refused call leaves the thread as it was
}

}  // namespace
}  // namespace cotrain
