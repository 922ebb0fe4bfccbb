#include "tools/registrations.h"

#include "tools/commands.h"

namespace cotrain {

void RegisterAll(CLI::App& app, int* exit_code) {
  AddEvalCommand(app, exit_code);
  AddRolloutCommand(app, exit_code);
  CLI::App* bench = AddBenchCommand(app);
  AddBenchEnvCommand(*bench, exit_code);
}

}  // namespace cotrain
