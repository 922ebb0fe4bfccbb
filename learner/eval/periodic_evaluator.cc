#include "learner/eval/periodic_evaluator.h"

#include <chrono>
#include <cstdio>
#include <limits>
#include <utility>
#include <vector>

#include "common/nn/models.h"
#include "common/nn/torch_policy.h"
#include "common/nn/weights.h"

namespace cotrain {

PeriodicEvaluator::PeriodicEvaluator(const Config& config)
    : env_(config.env),
      baselines_(config.baselines),
      model_(config.model),
      eval_(config.eval),
      every_(config.eval.every) {}

const std::vector<std::string>& PeriodicEvaluator::ColumnNames() {
  static const std::vector<std::string> names = {"eval_cotrained_return", "eval_cotrained_ospa",
                                                 "eval_p_return",         "eval_p_ospa",
                                                 "eval_random_return",    "eval_random_ospa"};
  return names;
}

Result<PeriodicEvalResult> PeriodicEvaluator::Run(const PolicyWeights& weights, int64_t iteration) {
  using Clock = std::chrono::steady_clock;
  const auto t0 = Clock::now();
  GaussianPolicy pi[kNumAgents] = {
      GaussianPolicy(ObsDim(AgentId::kObserver), AgentModel(model_, AgentId::kObserver)),
      GaussianPolicy(ObsDim(AgentId::kTarget), AgentModel(model_, AgentId::kTarget))};
  for (int a = 0; a < kNumAgents; ++a) {
    const AgentId id = static_cast<AgentId>(a);
    Status st = NamedTensorsToModule(weights.agents[a], *pi[a],
                                     std::string("evaluation ") + AgentName(id) + " policy");
    if (!st.ok()) return st;
    pi[a]->eval();
  }
  ModulePolicy observer(pi[0], AgentId::kObserver, "cotrained");
  ModulePolicy target(pi[1], AgentId::kTarget, "cotrained");
  PControllerObserver p(baselines_.k_observer);
  RandomPolicy random(AgentId::kObserver);
  const EvalConfig& e = eval_;
  PeriodicEvalResult r;
  r.iteration = iteration;
  r.version = weights.version;
  // One batched inference of the target per step for all three pairings.
  std::vector<CellResult> cells =
      EvaluateObservers({&observer, &p, &random}, target, env_, e.episodes, e.seed, e.num_envs);
  r.cotrained = std::move(cells[0]);
  r.p = std::move(cells[1]);
  r.random = std::move(cells[2]);
  // The per-episode lists are not needed after aggregation; keep the result small.
  r.cotrained.per_episode.clear();
  r.p.per_episode.clear();
  r.random.per_episode.clear();
  r.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  return r;
}

Status PeriodicEvaluator::Update(int64_t iteration, const PolicyWeights& weights, MetricsRow* row) {
  const double nan = std::numeric_limits<double>::quiet_NaN();
  double v[6] = {nan, nan, nan, nan, nan, nan};
  Status status;
  evaluated_now_ = false;
  if (Due(iteration)) {
    Result<PeriodicEvalResult> r = Run(weights, iteration);
    if (r.ok()) {
      last_ = *r;
      evaluated_now_ = true;
      ++evaluations_;
      total_seconds_ += last_.seconds;
      const double got[6] = {last_.cotrained.observer_return.mean, last_.cotrained.ospa.mean,
                             last_.p.observer_return.mean,         last_.p.ospa.mean,
                             last_.random.observer_return.mean,    last_.random.ospa.mean};
      for (int i = 0; i < 6; ++i) v[i] = got[i];
    } else {
      status = r.status();
    }
  }
  const auto& names = ColumnNames();
  for (int i = 0; i < 6; ++i) row->extra.emplace_back(names[i], v[i]);
  return status;
}

std::string PeriodicEvaluator::ProgressSuffix() const {
  if (!evaluated_now_) return "";
  char buf[200];
  std::snprintf(buf, sizeof buf, " | eval R co %.1f p %.1f rnd %.1f, ospa %.0f/%.0f/%.0f (%.2f s)",
                last_.cotrained.observer_return.mean, last_.p.observer_return.mean,
                last_.random.observer_return.mean, last_.cotrained.ospa.mean, last_.p.ospa.mean,
                last_.random.ospa.mean, last_.seconds);
  return buf;
}

}  // namespace cotrain
