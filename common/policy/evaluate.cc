#include "common/policy/evaluate.h"

#include <algorithm>
#include <cmath>
#include <memory>
#include <vector>

#include "common/env/vector_env.h"
#include "common/util/check.h"
#include "common/util/rng.h"

namespace cotrain {

MeanTwoSigma Summarize(const std::vector<double>& v) {
  MeanTwoSigma r;
  if (v.empty()) return r;
  double sum = 0.0;
  for (double x : v) sum += x;
  r.mean = sum / static_cast<double>(v.size());
  double ss = 0.0;
  for (double x : v) ss += (x - r.mean) * (x - r.mean);
  r.two_sigma = 2.0 * std::sqrt(ss / static_cast<double>(v.size()));
  return r;
}

CellResult Evaluate(Policy& observer, Policy& target, const EnvConfig& env, int episodes,
                    uint64_t seed, int num_envs) {
  return EvaluateObservers({&observer}, target, env, episodes, seed, num_envs)[0];
}

std::vector<CellResult> EvaluateObservers(const std::vector<Policy*>& observers, Policy& target,
                                          const EnvConfig& env, int episodes, uint64_t seed,
                                          int num_envs) {
  COTRAIN_CHECK_GT(episodes, 0);
  COTRAIN_CHECK_GT(observers.size(), 0u);
  COTRAIN_CHECK(target.agent() == AgentId::kTarget);
  for (const Policy* o : observers) {
    COTRAIN_CHECK(o != nullptr);
    COTRAIN_CHECK(o->agent() == AgentId::kObserver);
  }
  const int n = static_cast<int>(observers.size());
  const int k = std::max(1, std::min(num_envs, episodes));
  const int tdim = ObsDim(AgentId::kTarget);
  std::vector<std::unique_ptr<VectorEnv>> venvs;
  for (int p = 0; p < n; ++p) {
    venvs.push_back(std::make_unique<VectorEnv>(env, k, seed, EpisodeSeeding::kPerEpisode));
    venvs.back()->Reset();
  }
  // The target acts on the pairings' rows side by side: pairing p's copies are rows p*k ...
  std::vector<float> a_obs(static_cast<size_t>(k)), a_tgt(static_cast<size_t>(n) * k);
  std::vector<float> t_obs(static_cast<size_t>(n) * k * tdim);
  std::vector<double> t_bearing(static_cast<size_t>(n) * k);
  std::vector<Rng> t_rngs(static_cast<size_t>(n) * k);
  std::vector<CellResult> cells(static_cast<size_t>(n));
  std::vector<int> collected(static_cast<size_t>(n), 0);
  for (CellResult& c : cells) c.per_episode.resize(static_cast<size_t>(episodes));
  int pairings_left = n;
  while (pairings_left > 0) {
    for (int p = 0; p < n; ++p) {
      VectorEnv& v = *venvs[static_cast<size_t>(p)];
      std::copy_n(v.obs(AgentId::kTarget), k * tdim,
                  t_obs.begin() + static_cast<ptrdiff_t>(p) * k * tdim);
      std::copy_n(v.true_bearing(AgentId::kTarget), k,
                  t_bearing.begin() + static_cast<ptrdiff_t>(p) * k);
      std::copy_n(v.policy_rngs(AgentId::kTarget), k,
                  t_rngs.begin() + static_cast<ptrdiff_t>(p) * k);
    }
    target.Act({n * k, t_obs.data(), t_bearing.data(), t_rngs.data()}, a_tgt.data());
    for (int p = 0; p < n; ++p) {
      VectorEnv& v = *venvs[static_cast<size_t>(p)];
      std::copy_n(t_rngs.begin() + static_cast<ptrdiff_t>(p) * k, k,
                  v.policy_rngs(AgentId::kTarget));
      if (collected[static_cast<size_t>(p)] >= episodes) continue;  // done: its copies rest
      observers[static_cast<size_t>(p)]->Act(
          {k, v.obs(AgentId::kObserver), v.true_bearing(AgentId::kObserver),
           v.policy_rngs(AgentId::kObserver)},
          a_obs.data());
      v.Step(a_obs.data(), a_tgt.data() + static_cast<ptrdiff_t>(p) * k);
      for (const FinishedEpisode& f : v.finished()) {
        if (f.episode_id < episodes) {
          cells[static_cast<size_t>(p)].per_episode[static_cast<size_t>(f.episode_id)] = f.stats;
          if (++collected[static_cast<size_t>(p)] == episodes) --pairings_left;
        }
      }
    }
  }
  for (CellResult& cell : cells) {
    std::vector<double> ret, ospa;
    double len = 0.0;
    for (const EpisodeStats& s : cell.per_episode) {
      ret.push_back(s.observer_return);
      ospa.push_back(s.ospa);
      len += s.length;
    }
    cell.episodes = episodes;
    cell.observer_return = Summarize(ret);
    cell.ospa = Summarize(ospa);
    cell.length_mean = len / episodes;
  }
  return cells;
}

}  // namespace cotrain
