// The defaults of every binary run without --config: configs/default.yaml, compiled in at build
// time (common/CMakeLists.txt generates default_config.cc from the file), so that the file and the
// defaults a user gets are one thing, wherever the binary runs. The C++ structs' own initial
// values (`Config{}`) are the library's and the tests' starting point, not a training default.
#pragma once

#include <string>

#include "common/config/config.h"
#include "common/util/status.h"

namespace cotrain {

// The text of configs/default.yaml as it was when the binary was built.
const char* DefaultConfigYaml();

// DefaultConfigYaml() loaded and validated (origin "configs/default.yaml (built in)").
Result<Config> LoadDefaultConfig();

// The config of a binary's --config: the file `path` over configs/default.yaml (every key the file
// does not set is the default file's; LoadConfigOver), or LoadDefaultConfig() when `path` is
// empty. `cotrain config --print --config F` shows the result.
Result<Config> LoadConfigOrDefault(const std::string& path);

}  // namespace cotrain
