#include "common/nn/torch_policy.h"

#include <algorithm>
#include <filesystem>

#include "common/nn/checkpoint_files.h"

namespace cotrain {

void ModulePolicy::Act(const ActInput& in, float* actions) {
  torch::NoGradGuard ng;
  const torch::Tensor obs =
      torch::from_blob(const_cast<float*>(in.obs), {in.batch, ObsDim(agent_)}, torch::kFloat32);
  const torch::Tensor mean = pi_->forward(obs).first.clamp(-1.0, 1.0).contiguous();
  std::copy(mean.data_ptr<float>(), mean.data_ptr<float>() + in.batch, actions);
}

void ScriptPolicy::Act(const ActInput& in, float* actions) {
  torch::NoGradGuard ng;
  const torch::Tensor obs =
      torch::from_blob(const_cast<float*>(in.obs), {in.batch, ObsDim(agent_)}, torch::kFloat32);
  const torch::Tensor a = module_.forward({obs}).toTensor().contiguous();
  std::copy(a.data_ptr<float>(), a.data_ptr<float>() + in.batch, actions);
}

Result<std::unique_ptr<Policy>> LoadScriptPolicy(const std::string& file, AgentId agent) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec)) {
    return NotFound("TorchScript policy file '" + file + "' does not exist");
  }
  try {
    torch::jit::Module m = torch::jit::load(file);
    m.eval();
    torch::NoGradGuard ng;
    const torch::Tensor probe = torch::zeros({2, ObsDim(agent)});
    const torch::Tensor out = m.forward({probe}).toTensor();
    if (out.scalar_type() != torch::kFloat32 || out.dim() != 2 || out.size(0) != 2 ||
        out.size(1) != 1) {
      return InvalidArgument(
          "TorchScript policy '" + file + "' maps [2, " + std::to_string(ObsDim(agent)) +
          "] observations to a tensor of the wrong shape or dtype (not a float32 [2, 1]; not the " +
          AgentName(agent) + "'s policy?)");
    }
    return std::unique_ptr<Policy>(new ScriptPolicy(std::move(m), agent, "ts:" + file));
  } catch (const std::exception& e) {
    return InvalidArgument("cannot use '" + file + "' as the " + AgentName(agent) +
                           "'s TorchScript policy: " + std::string(e.what()).substr(0, 400));
  }
}

Result<GaussianPolicy> LoadCheckpointPolicyNet(const std::string& dir, AgentId agent) {
  Result<std::string> resolved = ResolveCheckpointDir(dir);
  if (!resolved.ok()) return resolved.status();
  Result<Config> cfg = LoadCheckpointConfig(*resolved);
  if (!cfg.ok()) return cfg.status();
  ActorCritic ac(ObsDim(agent), CriticInputDim(agent, cfg->model), AgentModel(cfg->model, agent));
  try {
    LoadModuleChecked(*ac,
                      (std::filesystem::path(*resolved) / CheckpointModelFile(agent)).string());
  } catch (const std::exception& e) {
    return DataLoss("checkpoint '" + *resolved + "': cannot load the " + AgentName(agent) +
                    " model: " + std::string(e.what()).substr(0, 400));
  }
  ac->eval();
  return ac->pi;
}

Result<std::unique_ptr<Policy>> LoadCheckpointPolicy(const std::string& dir, AgentId agent) {
  Result<GaussianPolicy> pi = LoadCheckpointPolicyNet(dir, agent);
  if (!pi.ok()) return pi.status();
  return std::unique_ptr<Policy>(new ModulePolicy(*pi, agent, "ckpt:" + dir));
}

void RegisterTorchPolicies() {
  RegisterPolicyScheme("ts", [](const std::string& arg, AgentId agent, const Config&) {
    return LoadScriptPolicy(arg, agent);
  });
  RegisterPolicyScheme("ckpt", [](const std::string& arg, AgentId agent, const Config&) {
    return LoadCheckpointPolicy(arg, agent);
  });
}

}  // namespace cotrain
