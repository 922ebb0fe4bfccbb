#include "common/nn/checkpoint_files.h"

#include <map>
#include <sstream>
#include <stdexcept>

namespace cotrain {

Status SaveModule(const torch::nn::Module& module, const std::string& path) {
  std::ostringstream out;
  try {
    torch::serialize::OutputArchive archive;
    module.save(archive);
    archive.save_to(out);
  } catch (const std::exception& e) {
    return Internal("serialising '" + path + "' failed: " + e.what());
  }
  return WriteFileBytes(path, out.str());
}

Status SaveArchive(torch::serialize::OutputArchive& archive, const std::string& path) {
  std::ostringstream out;
  try {
    archive.save_to(out);
  } catch (const std::exception& e) {
    return Internal("serialising '" + path + "' failed: " + e.what());
  }
  return WriteFileBytes(path, out.str());
}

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
