#include "common/config/config.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <fstream>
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

namespace {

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

Result<Config> LoadConfigFromString(const std::string& yaml, const std::string& origin) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml);
  } catch (const YAML::Exception& e) {
    return InvalidArgument(origin + ": not valid YAML: " + e.what());
  }
  Config config;
  if (root.IsNull()) {  // An empty file means all defaults.
    COTRAIN_RETURN_IF_ERROR(ValidateConfig(config));
    return config;
  }
  if (!root.IsMap())
    return InvalidArgument(origin + ": the top level must be a mapping of sections");
  YamlLoader loader(root, "");
  VisitFields(config, loader);
  loader.CheckUnknownKeys();
  if (!loader.status().ok()) return InvalidArgument(origin + ": " + loader.status().message());
  Status st = ValidateConfig(config);
  if (!st.ok()) return InvalidArgument(origin + ": " + st.message());
  return config;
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
