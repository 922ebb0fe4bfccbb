#include "common/nn/export.h"

#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>

#include "common/env/vector_env.h"
#include "common/nn/checkpoint_layout.h"
#include "common/util/atomic_file.h"

namespace cotrain {

namespace {

// The cap as a TorchScript float literal with full precision.
std::string LogStdMaxLiteral(const GaussianPolicy& pi) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", pi->log_std_max);
  std::string s = buf;
  if (s.find_first_of(".e") == std::string::npos) s += ".0";
  return s;
}

}  // namespace

std::vector<std::string> ObservationNames(AgentId agent) {
  if (agent == AgentId::kObserver) {
    return {"omega_O/omega_O_max", "kappa",  "d_tilde/d_max", "sin(theta_tilde)",
            "cos(theta_tilde)",    "S/S_max"};
  }
  return {"omega_T/omega_T_max", "d/d_max", "sin(theta_O)", "cos(theta_O)"};
}

torch::jit::Module BuildScriptModule(GaussianPolicy& pi, AgentId agent) {
  torch::jit::Module m(std::string("__torch__.cotrain.") +
                       (agent == AgentId::kObserver ? "ObserverPolicy" : "TargetPolicy"));
  torch::NoGradGuard ng;
  const auto& layers = pi->net->layers;
  std::ostringstream src;
  src << "def distribution(self, obs: Tensor) -> Tuple[Tensor, Tensor]:\n";
  src << "    h = obs\n";
  for (size_t i = 0; i < layers.size(); ++i) {
    const std::string w = "w" + std::to_string(i), b = "b" + std::to_string(i);
    m.register_parameter(w, layers[i]->weight.detach().clone(), false);
    m.register_parameter(b, layers[i]->bias.detach().clone(), false);
    src << "    h = torch.addmm(self." << b << ", h, self." << w << ".t())\n";
    if (i + 1 < layers.size()) src << "    h = torch.tanh(h)\n";
  }
  if (pi->free_log_std) {
    m.register_parameter("log_std", pi->log_std.detach().clone(), false);
    src << "    return h, torch.clamp(self.log_std.expand_as(h), max=" << LogStdMaxLiteral(pi)
        << ")\n";
  } else {
    src << "    return h.narrow(1, 0, 1), torch.clamp(h.narrow(1, 1, 1), max="
        << LogStdMaxLiteral(pi) << ")\n";
  }
  src << "\n";
  src << "def forward(self, obs: Tensor) -> Tensor:\n";
  src << "    mean, log_std = self.distribution(obs)\n";
  src << "    return torch.clamp(mean, -1.0, 1.0)\n";
  m.define(src.str());
  m.eval();
  return m;
}

std::string ExportMetaJson(AgentId agent, const Config& config, int64_t env_steps,
                           int64_t version) {
  nlohmann::json j;
  j["agent"] = AgentName(agent);
  j["observation_names"] = ObservationNames(agent);
  j["observation_dim"] = ObsDim(agent);
  j["action_range"] = {-1.0, 1.0};
  const PlatformConfig& p = agent == AgentId::kObserver ? config.env.observer : config.env.target;
  j["action_to_turn_rate"] = {{"omega_min", p.omega_min}, {"omega_max", p.omega_max}};
  const EnvConfig& e = config.env;
  j["env"] = {{"fov", e.fov},
              {"sigma_range", e.sigma_range},
              {"sigma_bearing", e.sigma_bearing},
              {"kappa_base", e.kappa_base},
              {"entropy_max", e.entropy_max},
              {"d_max", e.d_max},
              {"t_max", e.t_max},
              {"tau", e.tau},
              {"sigma_accel", e.sigma_accel},
              {"init_pos_sigma", e.init_pos_sigma},
              {"init_vel_sigma", e.init_vel_sigma},
              {"init_range_min", e.init_range_min},
              {"init_range_max", e.init_range_max},
              {"init_heading_jitter", e.init_heading_jitter},
              {"ospa_cutoff", e.ospa_cutoff},
              {"observer",
               {{"omega_min", e.observer.omega_min},
                {"omega_max", e.observer.omega_max},
                {"speed", e.observer.speed}}},
              {"target",
               {{"omega_min", e.target.omega_min},
                {"omega_max", e.target.omega_max},
                {"speed", e.target.speed}}}};
  j["training_steps"] = env_steps;
  j["policy_version"] = version;
  j["config_yaml"] = DumpConfig(config);
  return j.dump(2);
}

Status ExportPolicy(GaussianPolicy& pi, AgentId agent, const Config& config, int64_t env_steps,
                    int64_t version, const std::string& path) {
  try {
    torch::jit::Module m = BuildScriptModule(pi, agent);
    torch::jit::ExtraFilesMap extra;
    extra["meta.json"] = ExportMetaJson(agent, config, env_steps, version);
    // Serialised in memory (LibTorch's file writer throws from a destructor on a full disk),
    // then written atomically: an export is never half written.
    std::ostringstream out;
    m.save(out, extra);
    COTRAIN_RETURN_IF_ERROR(WriteFileAtomically(path, out.str()));
  } catch (const std::exception& e) {
    return Internal("exporting the " + std::string(AgentName(agent)) + " to '" + path +
                    "' failed: " + e.what());
  }
  return OkStatus();
}

}  // namespace cotrain
