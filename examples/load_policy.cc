// load_policy: loads a policy exported by cotrain (RUN/export/observer.pt or target.pt), prints
// what its meta.json says, then reads observations from stdin, one per line as comma-separated
// numbers (observation_dim of them, in the order of meta.json's observation_names), and prints
// the policy's deterministic action for each: forward(obs) = clamp(mean, -1, 1), one number per
// line in [-1, 1] ("%.9g"). The action maps to a turn rate linearly, omega = omega_min + (a + 1) /
// 2 (omega_max - omega_min) rad/s (meta.json's action_to_turn_rate).
//
//   build/bin/load_policy FILE.pt [--expect-agent observer|target] < observations.csv
//
// Uses LibTorch and nlohmann-json only: no code of the project. Exit 0 done; 1 the file cannot be
// loaded or evaluated; 2 bad arguments or bad input (a line with the wrong count of numbers, or
// another agent than --expect-agent), each with one line "load_policy: error: WHAT" on stderr.
#include <torch/script.h>

#include <algorithm>
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>
#include <vector>

namespace {

// LibTorch's messages carry a backtrace after the first line; the error is one line.
std::string FirstLine(const std::string& s) {
  return s.substr(0, std::min(s.find('\n'), size_t{300}));
}

int Fail(int code, const std::string& what) {
  std::cerr << "load_policy: error: " << what << "\n";
  return code;
}

// Parses one line of comma-separated numbers; false when a field is not a number.
bool ParseLine(const std::string& line, std::vector<float>* out) {
  out->clear();
  std::stringstream ss(line);
  std::string field;
  while (std::getline(ss, field, ',')) {
    try {
      size_t used = 0;
      const float v = std::stof(field, &used);
      if (field.find_first_not_of(" \t\r", used) != std::string::npos) return false;
      out->push_back(v);
    } catch (const std::exception&) {
      return false;
    }
  }
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  std::string file, expect_agent;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "-h" || a == "--help") {
      std::cout << "Usage: load_policy FILE.pt [--expect-agent observer|target] < obs.csv\n"
                   "Loads a cotrain TorchScript policy, prints its meta.json summary on stderr\n"
                   "and one action per observation line (comma-separated) on stdout.\n";
      return 0;
    }
    if (a == "--expect-agent" && i + 1 < argc) {
      expect_agent = argv[++i];
    } else if (file.empty() && !a.empty() && a[0] != '-') {
      file = a;
    } else {
      return Fail(2, "unexpected argument '" + a + "' (see --help)");
    }
  }
  if (file.empty()) return Fail(2, "no policy file given (see --help)");

  torch::jit::Module module;
  torch::jit::ExtraFilesMap extra{{"meta.json", ""}};
  try {
    module = torch::jit::load(file, torch::kCPU, extra);
  } catch (const std::exception& e) {
    return Fail(1, "cannot load '" + file + "': " + FirstLine(e.what()));
  }
  module.eval();
  nlohmann::json meta;
  try {
    meta = nlohmann::json::parse(extra["meta.json"]);
  } catch (const std::exception&) {
    return Fail(2, "'" + file + "' has no meta.json: not a cotrain export");
  }
  const std::string agent = meta.value("agent", "");
  const int64_t dim = meta.value("observation_dim", int64_t{0});
  if (!expect_agent.empty() && agent != expect_agent) {
    return Fail(2, "'" + file + "' is the " + agent + "'s policy, not the " + expect_agent + "'s");
  }
  std::cerr << "load_policy: " << agent << " policy, observation_dim " << dim << ", trained "
            << meta.value("training_steps", int64_t{0}) << " env steps\n";

  torch::NoGradGuard no_grad;
  std::string line;
  std::vector<float> obs;
  long line_no = 0;
  while (std::getline(std::cin, line)) {
    ++line_no;
    if (line.empty()) continue;
    if (!ParseLine(line, &obs) || static_cast<int64_t>(obs.size()) != dim) {
      return Fail(2, "line " + std::to_string(line_no) + ": expected " + std::to_string(dim) +
                         " comma-separated numbers (the " + agent + "'s observation)");
    }
    const torch::Tensor x = torch::from_blob(obs.data(), {1, dim}, torch::kFloat32).clone();
    float action = 0;
    try {
      action = module.forward({x}).toTensor().item<float>();
    } catch (const std::exception& e) {
      return Fail(1, "forward failed: " + FirstLine(e.what()));
    }
    std::printf("%.9g\n", action);
  }
  return 0;
}
