#include "common/nn/weights.h"

#include <cmath>
#include <cstring>
#include <sstream>

namespace cotrain {

namespace {
std::string ShapeString(const std::vector<int64_t>& s) {
  std::ostringstream os;
  os << "[";
  for (size_t i = 0; i < s.size(); ++i) os << (i ? ", " : "") << s[i];
  os << "]";
  return os.str();
}
}  // namespace

std::vector<NamedTensor> ModuleToNamedTensors(const torch::nn::Module& module) {
  std::vector<NamedTensor> out;
  for (const auto& item : module.named_parameters(/*recurse=*/true)) {
    NamedTensor nt;
    nt.name = item.key();
    const torch::Tensor t = item.value().detach().contiguous().to(torch::kFloat32);
    nt.shape.assign(t.sizes().begin(), t.sizes().end());
    nt.data.resize(static_cast<size_t>(t.numel()));
    std::memcpy(nt.data.data(), t.data_ptr<float>(), nt.data.size() * sizeof(float));
    out.push_back(std::move(nt));
  }
  return out;
}

Status NamedTensorsToModule(const std::vector<NamedTensor>& tensors, torch::nn::Module& module,
                            const std::string& what) {
  auto params = module.named_parameters(/*recurse=*/true);
  if (params.size() != tensors.size()) {
    return InvalidArgument(what + ": expected " + std::to_string(params.size()) + " tensors, got " +
                           std::to_string(tensors.size()));
  }
  for (size_t i = 0; i < tensors.size(); ++i) {
    const auto& p = params[i];
    const NamedTensor& nt = tensors[i];
    if (nt.name != p.key()) {
      return InvalidArgument(what + ": tensor " + std::to_string(i) + " is named '" + nt.name +
                             "', expected '" + p.key() + "'");
    }
    std::vector<int64_t> want(p.value().sizes().begin(), p.value().sizes().end());
    if (nt.shape != want) {
      return InvalidArgument(what + ": tensor '" + nt.name + "' has shape " +
                             ShapeString(nt.shape) + ", expected " + ShapeString(want));
    }
    if (static_cast<int64_t>(nt.data.size()) != p.value().numel()) {
      return InvalidArgument(what + ": tensor '" + nt.name + "' has " +
                             std::to_string(nt.data.size()) + " values, expected " +
                             std::to_string(p.value().numel()));
    }
    for (float x : nt.data) {
      if (!std::isfinite(x))
        return InvalidArgument(what + ": tensor '" + nt.name + "' is not finite");
    }
  }
  torch::NoGradGuard ng;
  for (size_t i = 0; i < tensors.size(); ++i) {
    torch::Tensor dst = params[i].value();
    std::memcpy(dst.data_ptr<float>(), tensors[i].data.data(),
                tensors[i].data.size() * sizeof(float));
  }
  return OkStatus();
}

}  // namespace cotrain
