// Registers every sub-command and policy scheme of the `cotrain` binary.
#pragma once

#include <CLI/CLI.hpp>

namespace cotrain {
void RegisterAll(CLI::App& app, int* exit_code);
}  // namespace cotrain
