// Fuzz target: the YAML config loader. Any input must give either a Status error or a config that
// validates, dumps and reloads to the same dump; never a crash, hang or sanitizer report.
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "common/config/config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  cotrain::Result<cotrain::Config> r = cotrain::LoadConfigFromString(text, "<fuzz>");
  if (!r.ok()) {
    if (r.status().message().empty()) std::abort();  // every error names its problem
    return 0;
  }
  const std::string dumped = cotrain::DumpConfig(*r);
  cotrain::Result<cotrain::Config> again = cotrain::LoadConfigFromString(dumped, "<dump>");
  if (!again.ok() || cotrain::DumpConfig(*again) != dumped) std::abort();
  return 0;
}
