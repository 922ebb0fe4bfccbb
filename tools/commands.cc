#include "tools/commands.h"

#include <chrono>
#include <iostream>
#include <memory>
#include <sstream>

#include "common/env/vector_env.h"
#include "common/policy/evaluate.h"
#include "common/policy/policy.h"
#include "common/util/atomic_file.h"
#include "common/util/cli.h"
#include "tools/trace.h"

namespace cotrain {

int CommandError(const std::string& command, const std::string& message) {
  std::cerr << "cotrain " << command << ": error: " << message << std::endl;
  return 2;
}

int RuntimeError(const std::string& command, const std::string& message) {
  std::cerr << "cotrain " << command << ": error: " << message << std::endl;
  return 1;
}

std::vector<std::string> SplitList(const std::string& s) {
  std::vector<std::string> out;
  size_t start = 0;
  while (true) {
    const size_t comma = s.find(',', start);
    out.push_back(s.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return out;
}

namespace {

struct EvalOptions {
  std::string observers;
  std::string targets;
  int episodes = 50;
  uint64_t seed = 0;
  std::string format = "md";
  std::string config;
  int envs = 16;
};

int RunEval(const EvalOptions& o) {
  if (o.episodes < 1) return CommandError("eval", "--episodes must be at least 1");
  if (o.envs < 1) return CommandError("eval", "--envs must be at least 1");
  Result<Config> cfg = LoadConfigOrDefault(o.config);
  if (!cfg.ok()) return CommandError("eval", cfg.status().message());
  const std::vector<std::string> obs_specs = SplitList(o.observers);
  const std::vector<std::string> tgt_specs = SplitList(o.targets);
  std::vector<std::unique_ptr<Policy>> obs_pols, tgt_pols;
  for (const auto& s : obs_specs) {
    auto p = MakePolicy(s, AgentId::kObserver, *cfg);
    if (!p.ok()) return CommandError("eval", p.status().message());
    obs_pols.push_back(std::move(p).value());
  }
  for (const auto& s : tgt_specs) {
    auto p = MakePolicy(s, AgentId::kTarget, *cfg);
    if (!p.ok()) return CommandError("eval", p.status().message());
    tgt_pols.push_back(std::move(p).value());
  }
  std::vector<CrossPlayCell> cells;
  for (size_t t = 0; t < tgt_pols.size(); ++t) {
    for (size_t b = 0; b < obs_pols.size(); ++b) {
      CrossPlayCell c;
      c.observer = obs_specs[b];
      c.target = tgt_specs[t];
      c.result = Evaluate(*obs_pols[b], *tgt_pols[t], cfg->env, o.episodes, o.seed, o.envs);
      cells.push_back(std::move(c));
    }
  }
  if (o.format == "json") {
    std::cout << CrossPlayJson(cells);
  } else {
    std::cout << CrossPlayMarkdown(cells, obs_specs, tgt_specs);
  }
  return 0;
}

struct RolloutOptions {
  std::string observer;
  std::string target;
  int episodes = 1;
  uint64_t seed = 0;
  std::string trace;
  std::string config;
};

int RunRollout(const RolloutOptions& o) {
  if (o.episodes < 1) return CommandError("rollout", "--episodes must be at least 1");
  Result<Config> cfg = LoadConfigOrDefault(o.config);
  if (!cfg.ok()) return CommandError("rollout", cfg.status().message());
  auto obs = MakePolicy(o.observer, AgentId::kObserver, *cfg);
  if (!obs.ok()) return CommandError("rollout", obs.status().message());
  auto tgt = MakePolicy(o.target, AgentId::kTarget, *cfg);
  if (!tgt.ok()) return CommandError("rollout", tgt.status().message());
  // Through the one file writer: a failed rollout leaves no partial trace behind.
  std::ostringstream out;
  const auto stats = WriteRolloutTrace(**obs, **tgt, cfg->env, o.episodes, o.seed, out);
  if (const Status st = WriteFileAtomically(o.trace, out.str()); !st.ok()) {
    return CommandError("rollout", "trace file: " + st.message());
  }
  for (size_t i = 0; i < stats.size(); ++i) {
    std::printf("episode %zu: return %.3f, length %d, ospa %.1f m, %s\n", i,
                stats[i].observer_return, stats[i].length, stats[i].ospa,
                stats[i].terminated ? "terminated" : "truncated");
  }
  return 0;
}

struct BenchEnvOptions {
  int envs = 64;
  double seconds = 2.0;
  uint64_t seed = 0;
};

int RunBenchEnv(const BenchEnvOptions& o) {
  if (o.envs < 1) return CommandError("bench env", "--envs must be at least 1");
  if (!(o.seconds > 0)) return CommandError("bench env", "--seconds must be positive");
  const Config cfg;
  VectorEnv venv(cfg.env, o.envs, o.seed);
  venv.Reset();
  std::vector<float> ao(o.envs), at(o.envs);
  Rng rng(o.seed);
  using Clock = std::chrono::steady_clock;
  int64_t steps = 0;
  int64_t episodes = 0;
  const auto start = Clock::now();
  double elapsed = 0.0;
  while (elapsed < o.seconds) {
    for (int rep = 0; rep < 64; ++rep) {
      for (int i = 0; i < o.envs; ++i) {
        ao[i] = static_cast<float>(rng.Uniform(-1.0, 1.0));
        at[i] = static_cast<float>(rng.Uniform(-1.0, 1.0));
      }
      venv.Step(ao.data(), at.data());
      steps += o.envs;
      episodes += static_cast<int64_t>(venv.finished().size());
    }
    elapsed = std::chrono::duration<double>(Clock::now() - start).count();
  }
  std::printf(
      "bench env: %d copies, random actions, one thread: %.0f env steps/s (%lld steps, %lld "
      "episodes, %.2f s, %.1f ns/step)\n",
      o.envs, steps / elapsed, static_cast<long long>(steps), static_cast<long long>(episodes),
      elapsed, 1e9 * elapsed / steps);
  return 0;
}

}  // namespace

void AddEvalCommand(CLI::App& app, int* exit_code) {
  auto o = std::make_shared<EvalOptions>();
  CLI::App* c = app.add_subcommand("eval", "cross-play matrix of observers against targets");
  c->add_option("--observer", o->observers, "observer SPEC[,SPEC...]")->required();
  c->add_option("--target", o->targets, "target SPEC[,SPEC...]")->required();
  c->add_option("--episodes", o->episodes, "episodes per cell")->capture_default_str();
  c->add_option("--seed", o->seed, "episode i is seeded seed + i")
      ->capture_default_str()
      ->check(WholeNumber());
  c->add_option("--format", o->format, "md or json")
      ->check(CLI::IsMember({"md", "json"}))
      ->capture_default_str();
  c->add_option("--config", o->config, "config YAML (default: configs/default.yaml, built in)");
  c->add_option("--envs", o->envs, "environment copies stepped together")->capture_default_str();
  c->callback([o, exit_code] { *exit_code = RunEval(*o); });
}

void AddRolloutCommand(CLI::App& app, int* exit_code) {
  auto o = std::make_shared<RolloutOptions>();
  CLI::App* c = app.add_subcommand(
      "rollout", "play episodes and write the trace CSV (docs/model.md, \"Trace files\")");
  c->add_option("--observer", o->observer, "observer SPEC")->required();
  c->add_option("--target", o->target, "target SPEC")->required();
  c->add_option("--episodes", o->episodes, "episodes")->capture_default_str();
  c->add_option("--seed", o->seed, "episode i is seeded seed + i")
      ->capture_default_str()
      ->check(WholeNumber());
  c->add_option("--trace", o->trace, "output CSV file")->required();
  c->add_option("--config", o->config, "config YAML (default: configs/default.yaml, built in)");
  c->callback([o, exit_code] { *exit_code = RunRollout(*o); });
}

void AddConfigCommand(CLI::App& app, int* exit_code) {
  auto path = std::make_shared<std::string>();
  auto print = std::make_shared<bool>(false);
  CLI::App* c = app.add_subcommand("config", "show the effective config");
  c->add_option("--config", *path, "config YAML (default: configs/default.yaml, built in)");
  c->add_flag("--print", *print,
              "print the effective config, every key (after defaults and RLlib aliases), as YAML");
  c->callback([path, print, exit_code] {
    if (!*print) {
      *exit_code = CommandError("config", "nothing to do: give --print");
      return;
    }
    Result<Config> cfg = LoadConfigOrDefault(*path);
    if (!cfg.ok()) {
      *exit_code = CommandError("config", cfg.status().message());
      return;
    }
    std::cout << DumpConfig(*cfg) << std::endl;
    *exit_code = 0;
  });
}

CLI::App* AddBenchCommand(CLI::App& app) {
  CLI::App* b = app.add_subcommand("bench", "throughput benchmarks");
  b->require_subcommand(1);
  return b;
}

void AddBenchEnvCommand(CLI::App& bench, int* exit_code) {
  auto o = std::make_shared<BenchEnvOptions>();
  CLI::App* c = bench.add_subcommand("env", "raw environment steps per second on one core");
  c->add_option("--envs", o->envs, "environment copies")->capture_default_str();
  c->add_option("--seconds", o->seconds, "measuring time")->capture_default_str();
  c->add_option("--seed", o->seed, "seed")->capture_default_str()->check(WholeNumber());
  c->callback([o, exit_code] { *exit_code = RunBenchEnv(*o); });
}

}  // namespace cotrain
