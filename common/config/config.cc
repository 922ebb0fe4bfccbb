#include "common/config/config.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "common/config/visitors.h"

namespace cotrain {

std::string Bounds::Describe() const {
  std::ostringstream os;
  os.precision(10);
  os << (lo_open ? "(" : "[") << lo << ", " << hi << (hi_open ? ")" : "]");
  return os.str();
}

std::string Bounds::InWords() const {
  const bool has_lo = std::isfinite(lo);
  const bool has_hi = std::isfinite(hi);
  const std::string low = std::string(lo_open ? "above " : "at least ") + FormatNumber(lo);
  const std::string high = std::string(hi_open ? "below " : "at most ") + FormatNumber(hi);
  if (has_lo && has_hi) {
    if (!lo_open && !hi_open) return "between " + FormatNumber(lo) + " and " + FormatNumber(hi);
    return low + " and " + high;
  }
  if (has_lo) return low;
  if (has_hi) return high;
  return "a number";
}

namespace {

// A key twice in one mapping: yaml-cpp keeps both and a lookup finds the first, so an override
// appended to a copy of a config would silently change nothing. Checked in every mapping, also
// inside sequences; `path` is the dotted key of `node` ("" at the top).
Status CheckDuplicateKeys(const YAML::Node& node, const std::string& path) {
  if (node.IsMap()) {
    std::map<std::string, int> first_line;
    for (auto it = node.begin(); it != node.end(); ++it) {
      if (!it->first.IsScalar()) continue;  // reported as "not a plain name" by the loader
      const std::string key = it->first.Scalar();
      const std::string full = path.empty() ? key : path + "." + key;
      const int line = it->first.Mark().line + 1;
      const auto [seen, inserted] = first_line.emplace(key, line);
      if (!inserted) {
        return InvalidArgument("duplicate key '" + full + "' (line " + std::to_string(line) +
                               "; first on line " + std::to_string(seen->second) + ")");
      }
      COTRAIN_RETURN_IF_ERROR(CheckDuplicateKeys(it->second, full));
    }
  } else if (node.IsSequence()) {
    for (size_t i = 0; i < node.size(); ++i) {
      COTRAIN_RETURN_IF_ERROR(CheckDuplicateKeys(node[i], path + "[" + std::to_string(i) + "]"));
    }
  }
  return OkStatus();
}

Status ValidatePlatform(const PlatformConfig& p, const std::string& name) {
  if (!(p.omega_min < p.omega_max)) {
    return InvalidArgument("env." + name + ".omega_min (" + FormatNumber(p.omega_min) +
                           ") must be below env." + name + ".omega_max (" +
                           FormatNumber(p.omega_max) + ")");
  }
  if (!(p.omega_max > 0.0)) {
    return InvalidArgument("env." + name + ".omega_max = " + FormatNumber(p.omega_max) +
                           " must be positive: observations divide the turn rate by it");
  }
  return OkStatus();
}

}  // namespace

Status ValidateConfig(const Config& c) {
  const EnvConfig& e = c.env;
  COTRAIN_RETURN_IF_ERROR(ValidatePlatform(e.observer, "observer"));
  COTRAIN_RETURN_IF_ERROR(ValidatePlatform(e.target, "target"));
  const double steps = e.t_max * e.tau;
  if (std::abs(steps - std::round(steps)) > 1e-9 || std::round(steps) < 1.0) {
    return InvalidArgument("env.t_max * env.tau = " + FormatNumber(steps) +
                           " must be a whole number of steps, at least 1");
  }
  if (!(e.init_range_min <= e.init_range_max)) {
    return InvalidArgument("env.init_range_min (" + FormatNumber(e.init_range_min) +
                           ") must not exceed env.init_range_max (" +
                           FormatNumber(e.init_range_max) + ")");
  }
  if (!(e.init_range_max < e.d_max)) {
    return InvalidArgument("env.init_range_max (" + FormatNumber(e.init_range_max) +
                           ") must be below env.d_max (" + FormatNumber(e.d_max) +
                           "): every episode would end at once");
  }
  return ValidateComponents(c);
}

namespace {

// The document of `yaml`, checked for what a merge would hide: a top level that is not a mapping,
// duplicate keys. Null for an empty document.
Result<YAML::Node> ParseDocument(const std::string& yaml, const std::string& origin) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml);
  } catch (const YAML::Exception& e) {
    return InvalidArgument(origin + ": not valid YAML: " + e.what());
  }
  if (root.IsNull()) return root;
  if (!root.IsMap()) {
    return InvalidArgument(origin + ": the top level must be a mapping of sections");
  }
  if (Status st = CheckDuplicateKeys(root, ""); !st.ok()) {
    return InvalidArgument(origin + ": " + st.message());
  }
  return root;
}

// `over`'s keys replace `base`'s (mappings merged key by key, anything else replaced whole; a
// key given under its RLlib alias replaces the key of either spelling).
void MergeInto(YAML::Node base, const YAML::Node& over) {
  for (auto it = over.begin(); it != over.end(); ++it) {
    if (!it->first.IsScalar()) {  // left for the loader to report
      base[it->first] = it->second;
      continue;
    }
    const std::string key = it->first.Scalar();
    if (it->second.IsMap() && base[key].IsMap()) {
      MergeInto(base[key], it->second);
      continue;
    }
    const std::string canonical = CanonicalKey(key);
    base.remove(canonical);
    if (const char* alias = RllibAliasOf(canonical)) base.remove(std::string(alias));
    base[key] = YAML::Clone(it->second);
  }
}

// Whether `section` of `root` sets `key` (under its own name or its RLlib alias).
bool Sets(const YAML::Node& root, const char* section, const char* key) {
  if (!root.IsDefined() || !root.IsMap()) return false;
  const YAML::Node s = root[section];
  if (!s.IsDefined() || !s.IsMap()) return false;  // (IsMap of a missing key throws)
  const char* alias = RllibAliasOf(key);
  return s[key].IsDefined() || (alias != nullptr && s[alias].IsDefined());
}

// A key set for both agents in `over` (ppo.lr, model.hidden, ...) is what both agents use: the
// base's per-agent values of that key (ppo.observer.lr, ...) are reset to "follow the shared
// value" unless `over` sets them too. Without this, `ppo: {lr: 1e-4}` over configs/default.yaml
// would change nothing, its per-agent rates taking precedence.
void FollowSharedKeys(const YAML::Node& over, YAML::Node* merged) {
  struct Shared {
    const char* section;
    const char* key;
    bool list;  // the per-agent "follow" value: [] for a list, 0 for a number
  };
  for (const Shared k : {Shared{"ppo", "lr", false}, Shared{"ppo", "num_sgd_iter", false},
                         Shared{"ppo", "sgd_minibatch_size", false},
                         Shared{"model", "hidden", true}, Shared{"model", "vf_hidden", true}}) {
    if (!Sets(over, k.section, k.key)) continue;
    for (const char* agent : {"observer", "target"}) {
      const bool own = Sets(over[k.section], agent, k.key);
      YAML::Node section = (*merged)[k.section];
      if (own || !section.IsDefined() || !section.IsMap()) continue;
      YAML::Node per = section[agent];
      if (!per.IsDefined() || !per.IsMap()) continue;
      const char* alias = RllibAliasOf(k.key);
      if (alias != nullptr) per.remove(std::string(alias));
      per[k.key] = k.list ? YAML::Node(YAML::NodeType::Sequence) : YAML::Node(0);
    }
  }
}

Result<Config> LoadDocument(const YAML::Node& root, const std::string& origin) {
  Config config;
  if (root.IsNull()) {  // An empty file means all defaults.
    COTRAIN_RETURN_IF_ERROR(ValidateConfig(config));
    return config;
  }
  YamlLoader loader(root, "");
  VisitFields(config, loader);
  loader.CheckUnknownKeys();
  if (!loader.status().ok()) return InvalidArgument(origin + ": " + loader.status().message());
  Status st = ValidateConfig(config);
  if (!st.ok()) return InvalidArgument(origin + ": " + st.message());
  return config;
}

}  // namespace

Result<Config> LoadConfigFromString(const std::string& yaml, const std::string& origin) {
  Result<YAML::Node> root = ParseDocument(yaml, origin);
  if (!root.ok()) return root.status();
  return LoadDocument(*root, origin);
}

Result<Config> LoadConfigOver(const std::string& base_yaml, const std::string& yaml,
                              const std::string& origin) {
  Result<YAML::Node> base = ParseDocument(base_yaml, "the base config");
  if (!base.ok()) return base.status();
  Result<YAML::Node> over = ParseDocument(yaml, origin);
  if (!over.ok()) return over.status();
  YAML::Node merged = base->IsNull() ? YAML::Node(YAML::NodeType::Map) : YAML::Clone(*base);
  if (!over->IsNull()) {
    MergeInto(merged, *over);
    FollowSharedKeys(*over, &merged);
  }
  return LoadDocument(merged, origin);
}

Result<Config> LoadConfigFromFile(const std::string& path) {
  std::ifstream in(path);
  if (!in) return NotFound("cannot read config file '" + path + "'");
  std::stringstream ss;
  ss << in.rdbuf();
  return LoadConfigFromString(ss.str(), path);
}

std::string DumpConfig(const Config& c) {
  YAML::Emitter out;
  out.SetDoublePrecision(17);
  out << YAML::BeginMap;
  YamlDumper dumper(out);
  VisitFields(const_cast<Config&>(c), dumper);
  out << YAML::EndMap;
  return std::string(out.c_str()) + "\n";
}

}  // namespace cotrain
