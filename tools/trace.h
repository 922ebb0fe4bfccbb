// The rollout trace of docs/model.md, section 12 and the cross-play tables of docs/service.md.
#pragma once

#include <cstdint>
#include <ostream>
#include <string>
#include <vector>

#include "common/config/config.h"
#include "common/policy/evaluate.h"
#include "common/policy/policy.h"

namespace cotrain {

// The trace's header line (no newline), docs/model.md, section 12 column order.
const std::string& TraceHeader();

// Plays `episodes` episodes (episode i seeded with seed + i, as Evaluate does) and writes one CSV
// row per time step to `out`, header first. Returns the per-episode statistics.
std::vector<EpisodeStats> WriteRolloutTrace(Policy& observer, Policy& target, const EnvConfig& env,
                                            int episodes, uint64_t seed, std::ostream& out);

struct CrossPlayCell {
  std::string observer;
  std::string target;
  CellResult result;
};

// docs/service.md JSON: {"cells":[{...}]}.
std::string CrossPlayJson(const std::vector<CrossPlayCell>& cells);
// Markdown: rows targets, columns observers; each cell "return ± 2σ / OSPA ± 2σ".
std::string CrossPlayMarkdown(const std::vector<CrossPlayCell>& cells,
                              const std::vector<std::string>& observers,
                              const std::vector<std::string>& targets);

}  // namespace cotrain
