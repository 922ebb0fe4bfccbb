#include "common/env/vector_env.h"

#include <algorithm>

#include "common/util/check.h"

namespace cotrain {

VectorEnv::VectorEnv(const EnvConfig& config, int num_envs, uint64_t seed, EpisodeSeeding seeding)
    : seeding_(seeding), seed_(seed) {
  COTRAIN_CHECK_GT(num_envs, 0);
  envs_.reserve(num_envs);
  for (int i = 0; i < num_envs; ++i) envs_.emplace_back(config, seed + static_cast<uint64_t>(i));
  episode_id_.assign(num_envs, 0);
  for (int a = 0; a < kNumAgents; ++a) {
    const int dim = ObsDim(static_cast<AgentId>(a));
    obs_[a].assign(static_cast<size_t>(num_envs) * dim, 0.0f);
    final_obs_[a].assign(static_cast<size_t>(num_envs) * dim, 0.0f);
    reward_[a].assign(num_envs, 0.0f);
    bearing_[a].assign(num_envs, 0.0);
    policy_rng_[a].resize(num_envs);
    for (int i = 0; i < num_envs; ++i) {
      policy_rng_[a][i].Seed(
          PolicyStreamSeed(seed + static_cast<uint64_t>(i), static_cast<AgentId>(a)));
    }
  }
  terminated_.assign(num_envs, 0);
  truncated_.assign(num_envs, 0);
  finished_.reserve(num_envs);
}

void VectorEnv::Reset() {
  next_episode_id_ = 0;
  finished_.clear();
  std::fill(terminated_.begin(), terminated_.end(), 0);
  std::fill(truncated_.begin(), truncated_.end(), 0);
  for (int i = 0; i < size(); ++i) {
    if (seeding_ == EpisodeSeeding::kPerCopy) {
      episode_id_[i] = next_episode_id_++;
    }
    ResetCopy(i);
  }
}

void VectorEnv::ResetCopy(int i) {
  if (seeding_ == EpisodeSeeding::kPerEpisode) {
    const int64_t id = next_episode_id_++;
    episode_id_[i] = id;
    const uint64_t s = seed_ + static_cast<uint64_t>(id);
    envs_[i].Seed(s);
    for (int a = 0; a < kNumAgents; ++a) {
      policy_rng_[a][i].Seed(PolicyStreamSeed(s, static_cast<AgentId>(a)));
    }
  }
  envs_[i].Reset(&obs_[0][static_cast<size_t>(i) * kObserverObsDim],
                 &obs_[1][static_cast<size_t>(i) * kTargetObsDim]);
  WriteBearings(i);
}

void VectorEnv::WriteBearings(int i) {
  bearing_[0][i] = envs_[i].true_bearing_to_target();
  bearing_[1][i] = envs_[i].true_bearing_to_observer();
}

void VectorEnv::Step(const float* actions_observer, const float* actions_target) {
  finished_.clear();
  for (int i = 0; i < size(); ++i) {
    float* oo = &obs_[0][static_cast<size_t>(i) * kObserverObsDim];
    float* ot = &obs_[1][static_cast<size_t>(i) * kTargetObsDim];
    const StepResult r = envs_[i].Step(actions_observer[i], actions_target[i], oo, ot);
    reward_[0][i] = static_cast<float>(r.reward_observer);
    reward_[1][i] = static_cast<float>(r.reward_target);
    terminated_[i] = r.terminated;
    truncated_[i] = r.truncated;
    if (r.done()) {
      std::copy(oo, oo + kObserverObsDim, &final_obs_[0][static_cast<size_t>(i) * kObserverObsDim]);
      std::copy(ot, ot + kTargetObsDim, &final_obs_[1][static_cast<size_t>(i) * kTargetObsDim]);
      finished_.push_back({i, episode_id_[i], envs_[i].episode_stats()});
      if (seeding_ == EpisodeSeeding::kPerCopy) episode_id_[i] = next_episode_id_++;
      ResetCopy(i);
    } else {
      WriteBearings(i);
    }
  }
  total_steps_ += size();
}

}  // namespace cotrain
