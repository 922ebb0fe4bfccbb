#include "tools/registrations.h"

#include "common/nn/torch_policy.h"
#include "tools/commands.h"

namespace cotrain {

// PPO commands (tools/train_local_command.cc, export_command.cc, bench_learner_command.cc).
void AddTrainLocalCommand(CLI::App& app, int* exit_code);
void AddExportCommand(CLI::App& app, int* exit_code);
void AddBenchLearnerCommand(CLI::App& bench, int* exit_code);
// Tools/exploit_command.cc.
void AddExploitCommand(CLI::App& app, int* exit_code);
// Service (tools/bench_rollout_command.cc).
void AddBenchRolloutCommand(CLI::App& bench, int* exit_code);
// Learner ranks (tools/bench_allreduce_command.cc).
void AddBenchAllreduceCommand(CLI::App& bench, int* exit_code);

void RegisterAll(CLI::App& app, int* exit_code) {
  RegisterTorchPolicies();
  AddTrainLocalCommand(app, exit_code);
  AddExportCommand(app, exit_code);
  AddExploitCommand(app, exit_code);
  AddEvalCommand(app, exit_code);
  AddRolloutCommand(app, exit_code);
  AddConfigCommand(app, exit_code);
  CLI::App* bench = AddBenchCommand(app);
  AddBenchEnvCommand(*bench, exit_code);
  AddBenchLearnerCommand(*bench, exit_code);
  AddBenchRolloutCommand(*bench, exit_code);
  AddBenchAllreduceCommand(*bench, exit_code);
}

}  // namespace cotrain
