// The frozen.* config keys: defaults keep both agents training, bad specs and unknown
// keys are errors at load naming the key and the value, and the section round-trips.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "common/config/config.h"

namespace cotrain {
namespace {

using ::testing::HasSubstr;

std::string ErrorOf(const std::string& yaml) {
  Result<Config> r = LoadConfigFromString(yaml, "test.yaml");
  EXPECT_FALSE(r.ok()) << "accepted: " << yaml;
  return r.ok() ? "" : r.status().message();
}

TEST(FrozenConfig, DefaultsTrainBothAgents) {
  const Config c;
  EXPECT_EQ(c.frozen.observer, "");
  EXPECT_EQ(c.frozen.target, "");
  Result<Config> r = LoadConfigFromString("seed: 3\n");
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(r->frozen.observer, "");
}

TEST(FrozenConfig, AcceptsEvalSpecsAndRoundTrips) {
  for (const std::string spec : {"p", "random", "ts:/a/observer.pt", "ckpt:runs/x"}) {
    Result<Config> r = LoadConfigFromString("frozen:\n  observer: '" + spec + "'\n");
    ASSERT_TRUE(r.ok()) << spec << ": " << r.status().message();
    EXPECT_EQ(r->frozen.observer, spec);
    Result<Config> back = LoadConfigFromString(DumpConfig(*r));
    ASSERT_TRUE(back.ok()) << back.status().message();
    EXPECT_EQ(back->frozen.observer, spec);
    EXPECT_EQ(back->frozen.target, "");
  }
}

TEST(FrozenConfig, BadValuesNameKeyAndValue) {
  std::string m = ErrorOf("frozen:\n  target: bogus\n");
  EXPECT_THAT(m, HasSubstr("frozen.target"));
  EXPECT_THAT(m, HasSubstr("bogus"));
  EXPECT_THAT(m, HasSubstr("test.yaml"));
  EXPECT_THAT(ErrorOf("frozen:\n  observer: 'ts:'\n"), HasSubstr("frozen.observer"));
  EXPECT_THAT(ErrorOf("frozen:\n  observer: [p]\n"), HasSubstr("frozen.observer"));
  EXPECT_THAT(ErrorOf("frozen:\n  observer: p\n  target: random\n"), HasSubstr("both set"));
  EXPECT_THAT(ErrorOf("frozen:\n  obsrver: p\n"), HasSubstr("unknown key 'frozen.obsrver'"));
}

}  // namespace
}  // namespace cotrain
