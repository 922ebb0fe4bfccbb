// Sub-commands of the `cotrain` tool. Each Add...Command registers its CLI11 sub-command; when the
// sub-command runs, its callback stores the process exit code in *exit_code.
#pragma once

#include <CLI/CLI.hpp>
#include <string>

#include "common/config/config.h"
#include "common/config/default_config.h"
#include "common/util/status.h"

namespace cotrain {

// LoadConfigOrDefault (common/config/default_config.h): `path`, or configs/default.yaml as built
// in when it is empty.

// Prints "cotrain <command>: error: <message>" to stderr and returns the exit code 2: bad usage,
// a bad config or a bad input file, found before any work.
int CommandError(const std::string& command, const std::string& message);
// The same message for a failure while working (I/O, a checkpoint, training); returns 1.
int RuntimeError(const std::string& command, const std::string& message);

// Splits "a,b,c" (empty parts are kept so that they are reported as errors).
std::vector<std::string> SplitList(const std::string& s);

void AddEvalCommand(CLI::App& app, int* exit_code);
// `cotrain config --print [--config F]`: the effective config as YAML.
void AddConfigCommand(CLI::App& app, int* exit_code);
void AddRolloutCommand(CLI::App& app, int* exit_code);
// `cotrain bench ...`; its sub-commands add themselves through the functions below.
CLI::App* AddBenchCommand(CLI::App& app);
void AddBenchEnvCommand(CLI::App& bench, int* exit_code);

}  // namespace cotrain
