#include "common/nn/checkpoint_files.h"

#include <charconv>
#include <map>
#include <stdexcept>

#include <cstdio>
#include <filesystem>

namespace cotrain {

namespace fs = std::filesystem;

std::string CheckpointModelFile(AgentId agent) { return std::string(AgentName(agent)) + "_model.pt"; }
std::string CheckpointOptimFile(AgentId agent) { return std::string(AgentName(agent)) + "_optim.pt"; }

std::string CheckpointDirName(int64_t iteration) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%s%08lld", kCheckpointPrefix, static_cast<long long>(iteration));
  return buf;
}

Status CheckCheckpointComplete(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return NotFound("checkpoint '" + dir + "' is not a directory");
  if (!fs::exists(fs::path(dir) / kCheckpointMarker, ec)) {
    return DataLoss("checkpoint '" + dir + "' is partial: no " + kCheckpointMarker +
                    " marker (a save was interrupted)");
  }
  std::vector<std::string> files = {kCheckpointState, kCheckpointConfig};
  for (int a = 0; a < kNumAgents; ++a) {
    files.push_back(CheckpointModelFile(static_cast<AgentId>(a)));
    files.push_back(CheckpointOptimFile(static_cast<AgentId>(a)));
  }
  for (const auto& f : files) {
    if (!fs::exists(fs::path(dir) / f, ec)) {
      return DataLoss("checkpoint '" + dir + "' lacks " + f);
    }
  }
  return OkStatus();
}

Result<std::string> LatestCheckpointDir(const std::string& run_dir) {
  const fs::path root = fs::path(run_dir) / "checkpoints";
  std::error_code ec;
  if (!fs::is_directory(root, ec)) return NotFound("no checkpoints directory in '" + run_dir + "'");
  long long best = -1;
  std::string best_dir;
  for (const auto& entry : fs::directory_iterator(root, ec)) {
    const std::string name = entry.path().filename().string();
    std::error_code dir_ec;
    if (name.rfind(kCheckpointPrefix, 0) != 0 || !entry.is_directory(dir_ec)) continue;
    const std::string num = name.substr(std::string(kCheckpointPrefix).size());
    long long it = -1;
    const auto [end, err] = std::from_chars(num.data(), num.data() + num.size(), it);
    if (num.empty() || err != std::errc() || end != num.data() + num.size() || it < 0) continue;
    if (it <= best) continue;
    if (!CheckCheckpointComplete(entry.path().string()).ok()) continue;  // partial: skip
    best = it;
    best_dir = entry.path().string();
  }
  if (best < 0) return NotFound("no complete checkpoint in '" + root.string() + "'");
  return best_dir;
}

Result<std::string> ResolveCheckpointDir(const std::string& dir) {
  Status st = CheckCheckpointComplete(dir);
  if (st.ok()) return dir;
  std::error_code ec;
  if (fs::is_directory(fs::path(dir) / "checkpoints", ec)) return LatestCheckpointDir(dir);
  return st;
}

Result<Config> LoadCheckpointConfig(const std::string& dir) {
  return LoadConfigFromFile((fs::path(dir) / kCheckpointConfig).string());
}

}  // namespace cotrain

namespace cotrain {

void LoadModuleChecked(torch::nn::Module& module, const std::string& path) {
  std::vector<std::pair<std::string, std::vector<int64_t>>> expected;
  for (const auto& p : module.named_parameters(/*recurse=*/true)) {
    expected.emplace_back(p.key(), p.value().sizes().vec());
  }
  for (const auto& b : module.named_buffers(/*recurse=*/true)) {
    expected.emplace_back(b.key(), b.value().sizes().vec());
  }
  torch::serialize::InputArchive archive;
  archive.load_from(path);
  module.load(archive);
  std::map<std::string, torch::Tensor> loaded;
  for (const auto& p : module.named_parameters(true)) loaded[p.key()] = p.value();
  for (const auto& b : module.named_buffers(true)) loaded[b.key()] = b.value();
  for (const auto& [name, shape] : expected) {
    auto it = loaded.find(name);
    if (it == loaded.end()) throw std::runtime_error("'" + path + "' lacks tensor " + name);
    if (it->second.sizes().vec() != shape) {
      throw std::runtime_error("'" + path + "': tensor " + name + " has shape " +
                               c10::str(it->second.sizes()) + ", the model expects " +
                               c10::str(c10::IntArrayRef(shape)));
    }
    if (it->second.scalar_type() != torch::kFloat32) {
      throw std::runtime_error("'" + path + "': tensor " + name + " is not float32");
    }
  }
}

}  // namespace cotrain
