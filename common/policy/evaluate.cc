#include "common/policy/evaluate.h"

#include <algorithm>
#include <cmath>

#include "common/util/check.h"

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
  COTRAIN_CHECK_GT(episodes, 0);
  COTRAIN_CHECK(observer.agent() == AgentId::kObserver);
  COTRAIN_CHECK(target.agent() == AgentId::kTarget);
  const int k = std::max(1, std::min(num_envs, episodes));
  VectorEnv venv(env, k, seed, EpisodeSeeding::kPerEpisode);
  venv.Reset();
  std::vector<float> a_obs(k), a_tgt(k);
  CellResult cell;
  cell.per_episode.resize(episodes);
  int collected = 0;
  while (collected < episodes) {
    observer.Act({k, venv.obs(AgentId::kObserver), venv.true_bearing(AgentId::kObserver),
                  venv.policy_rngs(AgentId::kObserver)},
                 a_obs.data());
    target.Act({k, venv.obs(AgentId::kTarget), venv.true_bearing(AgentId::kTarget),
                venv.policy_rngs(AgentId::kTarget)},
               a_tgt.data());
    venv.Step(a_obs.data(), a_tgt.data());
    for (const FinishedEpisode& f : venv.finished()) {
      if (f.episode_id < episodes) {
        cell.per_episode[f.episode_id] = f.stats;
        ++collected;
      }
    }
  }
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
  return cell;
}

}  // namespace cotrain
