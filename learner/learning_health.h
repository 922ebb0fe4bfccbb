// Warnings a user must see without reading metrics.csv: a critic that explains nothing of its
// value targets, or a policy whose learned action std is held at model.log_std_max, for
// kPatienceIterations in a row. One warning when a condition begins; it is re-armed once the
// condition ends. And, before the first iteration, a config whose free log-std can never be
// learned. Shared by every training driver.
#pragma once

#include <string>
#include <vector>

#include "common/config/config.h"
#include "learner/ppo.h"

namespace cotrain {

class LearningHealth {
 public:
  static constexpr int kPatienceIterations = 20;
  static constexpr double kDeadCriticExplainedVar = 0.05;
  static constexpr double kCappedShare = 0.9;  // of a batch's rows whose log-std sits at the cap

  explicit LearningHealth(const Config& config);

  // Empty, or the warning for a free, learned log-std that starts above model.log_std_max: the
  // cap is a clamp, so its gradient is zero there and the std stays exp(log_std_max) for the
  // whole run, as with model.learn_log_std: false (which says so). Such a config is accepted,
  // since checkpoints of earlier runs carry it; the per-iteration cap warning is then not given.
  static std::string FrozenLogStdWarning(const ModelConfig& model);

  // The warnings that begin with this iteration's statistics (usually none). `trained[a]` is
  // false for an agent that is not learning (frozen): it is never warned about.
  std::vector<std::string> Update(int64_t iteration, const AgentTrainStats (&agents)[kNumAgents],
                                  const bool (&trained)[kNumAgents]);

 private:
  bool cap_on_;
  double log_std_max_;
  int dead_critic_[kNumAgents] = {0, 0};  // consecutive iterations below kDeadCriticExplainedVar
  int capped_[kNumAgents] = {0, 0};       // consecutive iterations at the log-std cap
};

}  // namespace cotrain
