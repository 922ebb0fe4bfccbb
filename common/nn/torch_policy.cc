#include "common/nn/torch_policy.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <nlohmann/json.hpp>

#include "common/nn/blas.h"
#include "common/nn/checkpoint_files.h"
#include "common/nn/fast_math.h"
#include "common/util/check.h"

namespace cotrain {

void ModulePolicy::Act(const ActInput& in, float* actions) {
  if (in.batch <= 0) return;
  const std::vector<torch::nn::Linear>& layers = pi_->net->layers;
  const int rows = static_cast<int>(in.batch);
  const float* x = in.obs;
  int width = ObsDim(agent_);
  for (size_t i = 0; i < layers.size(); ++i) {
    const torch::Tensor& w = layers[i]->weight;
    const torch::Tensor& b = layers[i]->bias;
    COTRAIN_CHECK(w.scalar_type() == torch::kFloat32 && w.is_contiguous() && b.is_contiguous());
    COTRAIN_CHECK_EQ(w.size(1), width);
    const int out = static_cast<int>(w.size(0));
    std::vector<float>& y = h_[i % 2];
    y.resize(static_cast<size_t>(rows) * out);
    LinearForwardAsLibTorch(x, width, rows, width, w.data_ptr<float>(), b.data_ptr<float>(), out,
                            y.data());
    if (i + 1 < layers.size()) TanhInPlace(y.data(), static_cast<int64_t>(y.size()));
    x = y.data();
    width = out;
  }
  // The mean: the only output with a free log-std, else the first of (mean, log-std). clamp
  // as at::clamp: NaN stays NaN.
  for (int r = 0; r < rows; ++r) {
    const float m = x[static_cast<size_t>(r) * width];
    actions[r] = std::isnan(m) ? m : std::min(std::max(m, -1.0f), 1.0f);
  }
}

void ScriptPolicy::Act(const ActInput& in, float* actions) {
  torch::NoGradGuard ng;
  const torch::Tensor obs =
      torch::from_blob(const_cast<float*>(in.obs), {in.batch, ObsDim(agent_)}, torch::kFloat32);
  const torch::Tensor a = module_.forward({obs}).toTensor().contiguous();
  std::copy(a.data_ptr<float>(), a.data_ptr<float>() + in.batch, actions);
}

std::string FirstLineOf(const std::exception& e) {
  // A c10::Error's what() carries LibTorch's C++ backtrace ("Exception raised from ...",
  // "frame #0: ..."): never shown to a user.
  const auto* c10 = dynamic_cast<const c10::Error*>(&e);
  std::string text = c10 != nullptr ? c10->what_without_backtrace() : e.what();
  text = text.substr(0, text.find('\n'));
  if (text.size() > 400) text = text.substr(0, 400) + "...";
  return text;
}

Result<std::unique_ptr<Policy>> LoadScriptPolicy(const std::string& file, AgentId agent) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec)) {
    return NotFound("TorchScript policy file '" + file + "' does not exist");
  }
  try {
    torch::jit::ExtraFilesMap extra{{"meta.json", ""}};
    torch::jit::Module m = torch::jit::load(file, c10::nullopt, extra);
    // An export says whose policy it is (common/nn/export.cc); a module without meta.json is
    // only checked by its shapes below.
    const nlohmann::json meta = nlohmann::json::parse(extra["meta.json"], nullptr, false);
    if (meta.is_object() && meta.contains("agent") && meta["agent"].is_string() &&
        meta["agent"].get<std::string>() != AgentName(agent)) {
      const std::string says = meta["agent"].get<std::string>();
      return InvalidArgument("'" + file + "' is the " + says +
                             "'s policy (its meta.json says agent: " + says + "), not the " +
                             AgentName(agent) + "'s");
    }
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
                           "'s TorchScript policy: " + FirstLineOf(e));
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
                    " model: " + FirstLineOf(e));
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
