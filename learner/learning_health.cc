#include "learner/learning_health.h"

#include <cmath>
#include <cstdio>

namespace cotrain {

LearningHealth::LearningHealth(const Config& config)
    : cap_on_(config.model.log_std_max < 1e8 && config.model.learn_log_std &&
              FrozenLogStdWarning(config.model).empty()),
      log_std_max_(config.model.log_std_max) {}

std::string LearningHealth::FrozenLogStdWarning(const ModelConfig& m) {
  if (!m.free_log_std || !m.learn_log_std || !(m.init_log_std > m.log_std_max)) return "";
  char buf[640];
  std::snprintf(buf, sizeof buf,
                "model.init_log_std %g is above model.log_std_max %g with a free, learned log-std: "
                "the cap holds it with a zero gradient, so it is never learned and both agents' "
                "action std stays exp(%g) = %.3g for the whole run. Say so with "
                "model.learn_log_std: false and model.init_log_std: %g (the same training), or "
                "start at or below the cap to learn it (docs/training.md, \"A fixed std\")",
                m.init_log_std, m.log_std_max, m.log_std_max, std::exp(m.log_std_max),
                m.log_std_max);
  return buf;
}

std::vector<std::string> LearningHealth::Update(int64_t iteration,
                                                const AgentTrainStats (&agents)[kNumAgents],
                                                const bool (&trained)[kNumAgents]) {
  std::vector<std::string> warnings;
  char buf[512];
  for (int a = 0; a < kNumAgents; ++a) {
    if (!trained[a]) continue;
    const AgentTrainStats& s = agents[a];
    const char* name = AgentName(static_cast<AgentId>(a));
    // NaN (nothing of this agent in the batch) neither starts nor ends a condition.
    if (!std::isnan(s.explained_var)) {
      dead_critic_[a] = s.explained_var < kDeadCriticExplainedVar ? dead_critic_[a] + 1 : 0;
      if (dead_critic_[a] == kPatienceIterations) {
        std::snprintf(buf, sizeof buf,
                      "iteration %lld: the %s's critic has explained less than %.2f of its value "
                      "targets for %d iterations (now %.3f): its advantages are little better than "
                      "returns minus a constant (try ppo.value_normalization: true; "
                      "docs/training.md, \"Learning health\")",
                      static_cast<long long>(iteration), name, kDeadCriticExplainedVar,
                      kPatienceIterations, s.explained_var);
        warnings.emplace_back(buf);
      }
    }
    if (cap_on_ && !std::isnan(s.std_capped)) {
      capped_[a] = s.std_capped >= kCappedShare ? capped_[a] + 1 : 0;
      if (capped_[a] == kPatienceIterations) {
        std::snprintf(buf, sizeof buf,
                      "iteration %lld: the %s's action std has sat at its cap exp(%.3g) = %.3g "
                      "(model.log_std_max) on %.0f%% of its samples for %d iterations: it is not "
                      "becoming more deterministic",
                      static_cast<long long>(iteration), name, log_std_max_, std::exp(log_std_max_),
                      100.0 * s.std_capped, kPatienceIterations);
        warnings.emplace_back(buf);
      }
    }
  }
  return warnings;
}

}  // namespace cotrain
