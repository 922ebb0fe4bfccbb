#include "common/config/config.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "common/config/default_config.h"
#include "common/config/visitors.h"

namespace cotrain {
namespace {

using ::testing::HasSubstr;

std::string ErrorOf(const std::string& yaml) {
  Result<Config> r = LoadConfigFromString(yaml, "test.yaml");
  EXPECT_FALSE(r.ok()) << "accepted: " << yaml;
  return r.ok() ? "" : r.status().message();
}

TEST(Config, EmptyMeansSpecDefaults) {
  Result<Config> r = LoadConfigFromString("");
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const EnvConfig& e = r->env;
  EXPECT_EQ(e.fov, 1.4);
  EXPECT_EQ(e.sigma_range, 40.0);
  EXPECT_EQ(e.sigma_bearing, 0.005);
  EXPECT_EQ(e.kappa_base, 1.05);
  EXPECT_EQ(e.entropy_max, 50.0);
  EXPECT_EQ(e.d_max, 5000.0);
  EXPECT_EQ(e.max_steps(), 600);
  EXPECT_EQ(e.dt(), 2.0);
  EXPECT_EQ(e.observer.omega_min, -0.25);
  EXPECT_EQ(e.observer.omega_max, 0.25);
  EXPECT_EQ(e.observer.speed, 50.0);
  EXPECT_EQ(e.target.omega_min, -0.75);
  EXPECT_EQ(e.target.omega_max, 0.75);
  EXPECT_EQ(e.target.speed, 20.0);
  EXPECT_EQ(e.sigma_accel, 2.0);
  EXPECT_EQ(e.init_pos_sigma, 100.0);
  EXPECT_EQ(e.init_vel_sigma, 20.0);
  EXPECT_EQ(e.init_range_min, 1000.0);
  EXPECT_EQ(e.init_range_max, 3000.0);
  EXPECT_EQ(e.ospa_cutoff, 500.0);
  EXPECT_EQ(r->baselines.k_observer, 1.0);
  EXPECT_EQ(r->baselines.k_target, 0.2);
}

TEST(Config, OverridesAreApplied) {
  Result<Config> r = LoadConfigFromString("env:\n  fov: 2.0\n  target:\n    speed: 25\n");
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->env.fov, 2.0);
  EXPECT_EQ(r->env.target.speed, 25.0);
  EXPECT_EQ(r->env.target.omega_max, 0.75);
}

TEST(Config, UnknownKeysAreErrors) {
  EXPECT_THAT(ErrorOf("env:\n  fovv: 1.0\n"), HasSubstr("unknown key 'env.fovv'"));
  EXPECT_THAT(ErrorOf("envv:\n  fov: 1.0\n"), HasSubstr("unknown key 'envv'"));
  EXPECT_THAT(ErrorOf("env:\n  observer:\n    sped: 3\n"), HasSubstr("'env.observer.sped'"));
}

TEST(Config, WrongTypesNameKeyAndValue) {
  std::string m = ErrorOf("env:\n  fov: abc\n");
  EXPECT_THAT(m, HasSubstr("env.fov"));
  EXPECT_THAT(m, HasSubstr("abc"));
  EXPECT_THAT(m, HasSubstr("test.yaml"));
  EXPECT_THAT(ErrorOf("env:\n  fov: [1, 2]\n"), HasSubstr("env.fov"));
  EXPECT_THAT(ErrorOf("env: 3\n"), HasSubstr("'env' must be a mapping"));
  EXPECT_THAT(ErrorOf("ppo:\n  num_sgd_iter: 1.5\n"), HasSubstr("ppo.num_sgd_iter"));
  EXPECT_THAT(ErrorOf("model:\n  orthogonal_init: maybe\n"), HasSubstr("model.orthogonal_init"));
  EXPECT_THAT(ErrorOf("env:\n  fov: .nan\n"), HasSubstr("env.fov"));
  EXPECT_THAT(ErrorOf("- 1\n- 2\n"), HasSubstr("top level must be a mapping"));
  EXPECT_THAT(ErrorOf("env: {fov: 1.0\n"), HasSubstr("not valid YAML"));
  // Found by fuzz_config: a mapping as a key threw inside yaml-cpp.
  EXPECT_THAT(ErrorOf("env:\n ? fov: 1.0\n: 30\n"), HasSubstr("not a plain name"));
}

TEST(Config, ImpossibleValuesNameKeyAndValue) {
  std::string m = ErrorOf("env:\n  fov: -1\n");
  EXPECT_THAT(m, HasSubstr("env.fov"));
  EXPECT_THAT(m, HasSubstr("-1"));
  EXPECT_THAT(ErrorOf("env:\n  fov: 7\n"), HasSubstr("env.fov"));
  EXPECT_THAT(ErrorOf("env:\n  kappa_base: 1.0\n"), HasSubstr("env.kappa_base"));
  EXPECT_THAT(ErrorOf("env:\n  sigma_range: 0\n"), HasSubstr("env.sigma_range"));
  EXPECT_THAT(ErrorOf("env:\n  observer:\n    omega_min: 0.3\n"),
              HasSubstr("env.observer.omega_min"));
  EXPECT_THAT(ErrorOf("env:\n  t_max: 3\n"), HasSubstr("whole number of steps"));
  EXPECT_THAT(ErrorOf("env:\n  init_range_min: 4000\n"), HasSubstr("env.init_range_min"));
  EXPECT_THAT(ErrorOf("env:\n  init_range_max: 6000\n"), HasSubstr("env.d_max"));
  EXPECT_THAT(ErrorOf("ppo:\n  sgd_minibatch_size: 9000\n"), HasSubstr("ppo.sgd_minibatch_size"));
  EXPECT_THAT(ErrorOf("model:\n  learn_log_std: false\n"), HasSubstr("model.free_log_std"));
  EXPECT_THAT(ErrorOf("ppo:\n  value_norm_decay: 0\n"), HasSubstr("ppo.value_norm_decay"));
  EXPECT_THAT(ErrorOf("model:\n  target:\n    policy_ignores: [4]\n"),
              HasSubstr("model.target.policy_ignores entry 4 is not an observation entry (0..3)"));
  EXPECT_THAT(ErrorOf("model:\n  observer:\n    policy_ignores: [6]\n"),
              HasSubstr("model.observer.policy_ignores"));
  EXPECT_THAT(ErrorOf("model:\n  observer:\n    policy_ignores: [-1]\n"),
              HasSubstr("model.observer.policy_ignores"));
}

// Issue 35: a negative count was "not in the type's range"; every range is said in words.
TEST(Config, OutOfRangeSaysTheValidRangeInWords) {
  EXPECT_THAT(ErrorOf("train:\n  total_steps: -5\n"),
              HasSubstr("key 'train.total_steps' = -5 is out of range: it must be at least 1"));
  EXPECT_THAT(ErrorOf("train:\n  total_steps: 0\n"), HasSubstr("it must be at least 1"));
  EXPECT_THAT(ErrorOf("env:\n  fov: -1\n"), HasSubstr("= -1 is out of range: it must be above 0"));
  EXPECT_THAT(ErrorOf("train:\n  num_envs: -3\n"),
              HasSubstr("'train.num_envs' = -3 is out of range"));
  EXPECT_THAT(ErrorOf("train:\n  num_envs: 99999999999\n"),
              HasSubstr("expects an integer from -2147483648 to 2147483647"));
  EXPECT_EQ(Bounds::Closed(0, 1).InWords(), "between 0 and 1");
  EXPECT_EQ(Bounds::LeftOpen(0, 1).InWords(), "above 0 and at most 1");
  EXPECT_EQ(Bounds::Open(-1, 1).InWords(), "above -1 and below 1");
  EXPECT_EQ(Bounds::Positive().InWords(), "above 0");
  EXPECT_EQ(Bounds::NonNegative().InWords(), "at least 0");
}

// Issue 35: yaml-cpp keeps both of two equal keys and a lookup finds the first, so an override
// block appended to a copy of a config changed nothing. Anywhere in a config, it is an error naming
// the key and both lines.
TEST(Config, DuplicateKeysAreErrorsNamingKeyAndLines) {
  EXPECT_THAT(ErrorOf("train:\n  total_steps: 100\n  num_envs: 8\n  total_steps: 200\n"),
              HasSubstr("test.yaml: duplicate key 'train.total_steps' (line 4; first on line 2)"));
  EXPECT_THAT(ErrorOf("baselines:\n  k_observer: 1.0\nenv:\n  fov: 1.4\nbaselines:\n"
                      "  k_observer: 2.0\n"),
              HasSubstr("duplicate key 'baselines' (line 5; first on line 1)"));
  EXPECT_THAT(ErrorOf("env:\n  observer:\n    speed: 50\n    speed: 60\n"),
              HasSubstr("duplicate key 'env.observer.speed' (line 4; first on line 3)"));
  EXPECT_THAT(ErrorOf("env: {fov: 1.0, fov: 1.2}\n"), HasSubstr("duplicate key 'env.fov'"));
  // A shipped config with an override block appended: refused, not silently the old values.
  std::ifstream in("configs/default.yaml");  // tests run in the source root
  std::stringstream text;
  text << in.rdbuf();
  ASSERT_FALSE(text.str().empty());
  EXPECT_THAT(ErrorOf(text.str() + "train:\n  total_steps: 1000\n"),
              HasSubstr("duplicate key 'train'"));
}

// ppo.observer.* / ppo.target.*: 0 keeps the shared value; the override replaces it.
TEST(Config, PerAgentStepSizes) {
  Result<Config> r = LoadConfigFromString(
      "ppo:\n  lr: 0.001\n  num_sgd_iter: 6\n  target:\n    lr: 0.003\n"
      "    sgd_minibatch_size: 256\n");
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(r->ppo.observer.lr, 0.0);
  EXPECT_EQ(r->ppo.target.lr, 0.003);
  const AgentStepSizes obs = ResolveStepSizes(r->ppo, r->ppo.observer);
  const AgentStepSizes tgt = ResolveStepSizes(r->ppo, r->ppo.target);
  EXPECT_EQ(obs.lr, 0.001);
  EXPECT_EQ(obs.sgd_minibatch_size, r->ppo.sgd_minibatch_size);
  EXPECT_EQ(obs.lr_scale, 1.0);
  EXPECT_EQ(tgt.lr, 0.003);
  EXPECT_EQ(tgt.lr_scale, 0.003 / 0.001);
  EXPECT_EQ(tgt.num_sgd_iter, 6);
  EXPECT_EQ(tgt.sgd_minibatch_size, 256);
  EXPECT_THAT(ErrorOf("ppo:\n  target:\n    lr: -1\n"), HasSubstr("ppo.target.lr"));
  EXPECT_THAT(ErrorOf("ppo:\n  observer:\n    epochs: 3\n"),
              HasSubstr("unknown key 'ppo.observer.epochs'"));
  EXPECT_THAT(ErrorOf("ppo:\n  target:\n    sgd_minibatch_size: 9000\n"),
              HasSubstr("ppo.target.sgd_minibatch_size (9000) must not exceed"));
}

// model.<agent>.init_log_std: one agent's own exploration std under the shared cap.
TEST(Config, PerAgentInitLogStd) {
  Result<Config> r = LoadConfigFromString(
      "model:\n  init_log_std: -0.2\n  log_std_max: -0.2\n  target:\n    init_log_std: -0.5\n");
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_EQ(WithAgentModel(r->model, r->model.observer).init_log_std, -0.2);  // the shared one
  EXPECT_EQ(WithAgentModel(r->model, r->model.target).init_log_std, -0.5);
  EXPECT_EQ(WithAgentModel(r->model, r->model.target).log_std_max, -0.2);  // the cap is shared
  EXPECT_THAT(ErrorOf("model:\n  log_std_max: -0.2\n  observer:\n    init_log_std: 0\n"),
              HasSubstr("model.observer.init_log_std 0 is above model.log_std_max -0.2"));
  EXPECT_THAT(ErrorOf("model:\n  target:\n    init_log_std: 3\n"),
              HasSubstr("model.target.init_log_std 3 is above 2"));
  EXPECT_THAT(ErrorOf("model:\n  target:\n    init_log_std: -11\n"),
              HasSubstr("model.target.init_log_std"));
  Result<Config> back = LoadConfigFromString(DumpConfig(*r));
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  EXPECT_EQ(back->model.target.init_log_std, -0.5);
  EXPECT_EQ(back->model.observer.init_log_std, AgentModelConfig::kSharedLogStd);
}

// model.observer.* / model.target.*: an empty list keeps the shared widths.
TEST(Config, PerAgentWidths) {
  Result<Config> r = LoadConfigFromString(
      "model:\n  hidden: [32, 32]\n  vf_hidden: [48]\n  target:\n    hidden: [16, 8]\n");
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  EXPECT_TRUE(r->model.observer.hidden.empty());
  EXPECT_EQ(WithAgentModel(r->model, r->model.observer).hidden, (std::vector<int>{32, 32}));
  const ModelConfig tgt = WithAgentModel(r->model, r->model.target);
  EXPECT_EQ(tgt.hidden, (std::vector<int>{16, 8}));
  EXPECT_EQ(tgt.vf_hidden, (std::vector<int>{48}));  // not given: the shared one
  EXPECT_THAT(ErrorOf("model:\n  target:\n    hidden: [16, 0]\n"),
              HasSubstr("model.target.hidden[1]' = 0"));
  EXPECT_THAT(ErrorOf("model:\n  observer:\n    vf_hidden: 16\n"),
              HasSubstr("model.observer.vf_hidden"));
  EXPECT_THAT(ErrorOf("model:\n  target:\n    width: [16]\n"),
              HasSubstr("unknown key 'model.target.width'"));
  const std::string dumped = DumpConfig(*r);
  Result<Config> back = LoadConfigFromString(dumped);
  ASSERT_TRUE(back.ok()) << back.status().ToString() << "\n" << dumped;
  EXPECT_EQ(back->model.target.hidden, (std::vector<int>{16, 8}));
  EXPECT_TRUE(back->model.target.vf_hidden.empty());
  EXPECT_EQ(DumpConfig(*back), dumped);
}

TEST(Config, DumpRoundTrips) {
  Config c;
  c.env.fov = 1.2345678901234567;
  c.env.target.speed = 33.0;
  c.ppo.target.num_sgd_iter = 12;
  const std::string dumped = DumpConfig(c);
  Result<Config> back = LoadConfigFromString(dumped);
  ASSERT_TRUE(back.ok()) << back.status().ToString() << "\n" << dumped;
  EXPECT_EQ(back->env.fov, c.env.fov);
  EXPECT_EQ(back->env.target.speed, 33.0);
  EXPECT_EQ(back->ppo.target.num_sgd_iter, 12);
  EXPECT_EQ(DumpConfig(*back), dumped);
}

TEST(Config, MissingFileIsAnError) {
  Result<Config> r = LoadConfigFromFile("/nonexistent/cotrain.yaml");
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr("/nonexistent/cotrain.yaml"));
}

// Every config the project ships loads: the defaults, the paper's and the sweep's candidates
// (docs/training.md), whose tables must stay reproducible.
TEST(Config, EveryShippedConfigLoads) {
  int n = 0;
  for (const auto& dir : {"configs", "configs/candidates"}) {
    ASSERT_TRUE(std::filesystem::is_directory(dir)) << "run from the source root";
    for (const auto& e : std::filesystem::directory_iterator(dir)) {
      if (e.path().extension() != ".yaml") continue;
      Result<Config> r = LoadConfigFromFile(e.path().string());
      EXPECT_TRUE(r.ok()) << r.status().ToString();
      ++n;
    }
  }
  EXPECT_GE(n, 3);
}

// configs/default.yaml lists every environment key explicitly, with the model's default
// (docs/model.md, section 2).
TEST(Config, DefaultYamlListsEveryEnvironmentKeyWithSpecValue) {
  std::ifstream in("configs/default.yaml");
  ASSERT_TRUE(in) << "run from the source root";
  std::stringstream ss;
  ss << in.rdbuf();
  Result<Config> r = LoadConfigFromString(ss.str(), "configs/default.yaml");
  ASSERT_TRUE(r.ok()) << r.status().ToString();
  const YAML::Node root = YAML::Load(ss.str());
  KeyLister lister;
  Config defaults;
  VisitFields(defaults.env, lister);
  for (const std::string& key : lister.keys) {
    YAML::Node n = root["env"];
    std::string rest = key;
    for (size_t dot; (dot = rest.find('.')) != std::string::npos; rest = rest.substr(dot + 1)) {
      n.reset(n[rest.substr(0, dot)]);
    }
    EXPECT_TRUE(n[rest].IsDefined()) << "configs/default.yaml lacks env." << key;
  }
  const Config spec;
  EXPECT_EQ(YAML::Dump(YAML::Load(DumpConfig(*r))["env"]),
            YAML::Dump(YAML::Load(DumpConfig(spec))["env"]))
      << "configs/default.yaml's env values differ from the model's defaults";
}

std::string ReadDefaultYaml() {
  std::ifstream in("configs/default.yaml");
  EXPECT_TRUE(in) << "run from the source root";
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Issue 36: configs/default.yaml names every key of the config (so that it is the reference of
// the defaults), and the defaults every binary uses without --config are that file.
TEST(Config, DefaultYamlListsEveryKey) {
  const YAML::Node root = YAML::Load(ReadDefaultYaml());
  KeyLister lister;
  Config c;
  VisitFields(c, lister);
  ASSERT_GT(lister.keys.size(), 80u);
  for (const std::string& key : lister.keys) {
    YAML::Node n = root;
    std::string rest = key;
    for (size_t dot; (dot = rest.find('.')) != std::string::npos; rest = rest.substr(dot + 1)) {
      n.reset(n[rest.substr(0, dot)]);
    }
    EXPECT_TRUE(n.IsMap() && n[rest].IsDefined()) << "configs/default.yaml lacks " << key;
  }
}

TEST(Config, TheBuiltInDefaultsAreConfigsDefaultYaml) {
  EXPECT_EQ(std::string(DefaultConfigYaml()), ReadDefaultYaml())
      << "the binaries were built from another configs/default.yaml: rebuild";
  Result<Config> built_in = LoadDefaultConfig();
  ASSERT_TRUE(built_in.ok()) << built_in.status().message();
  Result<Config> file = LoadConfigFromFile("configs/default.yaml");
  ASSERT_TRUE(file.ok()) << file.status().message();
  EXPECT_EQ(DumpConfig(*built_in), DumpConfig(*file));
  Result<Config> none = LoadConfigOrDefault("");
  ASSERT_TRUE(none.ok());
  EXPECT_EQ(DumpConfig(*none), DumpConfig(*file));
  // The file is not the structs' own initial values (those are the library's starting point).
  EXPECT_NE(DumpConfig(*file), DumpConfig(Config{}));
}

// `yaml` written to a file of this name and read as a binary reads its --config
// (LoadConfigOrDefault); the file is removed again. *path: where it was.
Result<Config> LoadFileOverDefault(const std::string& name, const std::string& yaml,
                                   std::string* path = nullptr) {
  const std::filesystem::path f = std::filesystem::temp_directory_path() / name;
  std::ofstream(f) << yaml;
  Result<Config> r = LoadConfigOrDefault(f.string());
  std::filesystem::remove(f);
  if (path != nullptr) *path = f.string();
  return r;
}

// A --config file sets what it names; the rest is configs/default.yaml's (not the structs'
// initial values), and a key under its RLlib alias replaces the default file's spelling.
TEST(Config, AFileOfAFewKeysIsReadOverTheDefaultFile) {
  Result<Config> few = LoadFileOverDefault(
      "cotrain_config_test_few_keys.yaml",
      "train:\n  total_steps: 12345\nppo:\n  lambda_: 0.5\n  observer:\n    num_epochs: 4\n");
  ASSERT_TRUE(few.ok()) << few.status().message();
  Result<Config> def = LoadDefaultConfig();
  ASSERT_TRUE(def.ok());
  Config expected = *def;
  expected.train.total_steps = 12345;
  expected.ppo.lambda = 0.5;
  expected.ppo.observer.num_sgd_iter = 4;
  EXPECT_EQ(DumpConfig(*few), DumpConfig(expected));
  EXPECT_THAT(LoadConfigOrDefault("no/such/file.yaml").status().message(),
              HasSubstr("cannot read config file 'no/such/file.yaml'"));
  // Errors still name the user's file and key.
  std::string bad;
  Result<Config> r =
      LoadFileOverDefault("cotrain_config_test_bad.yaml", "train:\n  total_stepz: 1\n", &bad);
  ASSERT_FALSE(r.ok());
  EXPECT_THAT(r.status().message(), HasSubstr(bad + ": unknown key 'train.total_stepz'"));
}

// A key set for both agents (ppo.lr, ppo.num_sgd_iter, ppo.sgd_minibatch_size, model.hidden,
// model.vf_hidden) is what both agents use: the default file's per-agent values of that key give
// way, unless the file sets those too.
TEST(Config, ASharedKeyOverTheDefaultFileIsEachAgentsValue) {
  Result<Config> r = LoadFileOverDefault(
      "cotrain_config_test_shared.yaml",
      "ppo:\n  lr: 1.0e-4\n  num_epochs: 2\n  target:\n    lr: 2.0e-4\nmodel:\n  hidden: [8]\n");
  ASSERT_TRUE(r.ok()) << r.status().message();
  Result<Config> def = LoadDefaultConfig();
  ASSERT_TRUE(def.ok());
  ASSERT_NE(def->ppo.observer.lr, 0.0) << "the default file no longer sets a per-agent rate";
  EXPECT_EQ(r->ppo.lr, 1.0e-4);
  EXPECT_EQ(r->ppo.observer.lr, 0.0);   // follows ppo.lr
  EXPECT_EQ(r->ppo.target.lr, 2.0e-4);  // set by the file
  EXPECT_EQ(r->ppo.num_sgd_iter, 2);
  EXPECT_EQ(r->ppo.observer.num_sgd_iter, 0);
  EXPECT_EQ(r->ppo.target.num_sgd_iter, 0);
  // Not named by the file: the default file's per-agent minibatches stay.
  EXPECT_EQ(r->ppo.observer.sgd_minibatch_size, def->ppo.observer.sgd_minibatch_size);
  EXPECT_EQ(r->model.hidden, std::vector<int>{8});
  EXPECT_TRUE(r->model.observer.hidden.empty());
}

// Every shipped config sets every key that matters: read over the default file it is the same
// config as read alone, so that its results do not depend on which way a binary reads it.
TEST(Config, EveryShippedConfigMeansTheSameOverTheDefaultFile) {
  for (const auto& dir : {"configs", "configs/candidates"}) {
    for (const auto& e : std::filesystem::directory_iterator(dir)) {
      if (e.path().extension() != ".yaml") continue;
      Result<Config> alone = LoadConfigFromFile(e.path().string());
      Result<Config> over = LoadConfigOrDefault(e.path().string());
      ASSERT_TRUE(alone.ok() && over.ok()) << e.path();
      EXPECT_EQ(DumpConfig(*alone), DumpConfig(*over)) << e.path();
    }
  }
}

// RLlib's current key names are the same keys; both spellings at once is an error naming both.
TEST(Config, RllibsCurrentNamesAreAliases) {
  Result<Config> r = LoadConfigFromString(
      "ppo:\n  lambda_: 0.9\n  num_epochs: 7\n  minibatch_size: 128\n"
      "  target:\n    num_epochs: 3\n    minibatch_size: 64\n",
      "rllib.yaml");
  ASSERT_TRUE(r.ok()) << r.status().message();
  EXPECT_EQ(r->ppo.lambda, 0.9);
  EXPECT_EQ(r->ppo.num_sgd_iter, 7);
  EXPECT_EQ(r->ppo.sgd_minibatch_size, 128);
  EXPECT_EQ(r->ppo.target.num_sgd_iter, 3);
  EXPECT_EQ(r->ppo.target.sgd_minibatch_size, 64);
  EXPECT_THAT(ErrorOf("ppo:\n  lambda: 0.9\n  lambda_: 0.8\n"),
              HasSubstr("keys 'ppo.lambda' and 'ppo.lambda_' (RLlib's name for it) are both set"));
  // A bad value is reported under the name the file used.
  EXPECT_THAT(ErrorOf("ppo:\n  num_epochs: -1\n"), HasSubstr("ppo.num_epochs"));
  // An alias is a key of its own section only.
  EXPECT_THAT(ErrorOf("train:\n  num_epochs: 3\n"), HasSubstr("unknown key 'train.num_epochs'"));
}

}  // namespace
}  // namespace cotrain
