#include "learner/checkpoint.h"

#include <filesystem>
#include <fstream>
#include <iterator>
#include <utility>

#include "common/nn/checkpoint_files.h"
#include "common/util/rng_hex.h"

namespace cotrain {

namespace fs = std::filesystem;

namespace {

// state.json holds a few counters and two RNG states (~1 KiB); anything far larger is not ours.
constexpr std::uintmax_t kMaxStateBytes = 1 << 20;

Status SaveAdam(const FlatAdamState& a, const std::string& path) {
  torch::serialize::OutputArchive ar;
  ar.write("exp_avg", a.exp_avg);
  ar.write("exp_avg_sq", a.exp_avg_sq);
  ar.write("step", torch::tensor(a.step, torch::kInt64));
  return SaveArchive(ar, path);
}

// Throws std::runtime_error naming the problem (LibTorch's reader throws too).
void LoadAdam(FlatAdamState* a, const std::string& path) {
  torch::serialize::InputArchive ar;
  ar.load_from(path);
  torch::Tensor m, v, step;
  ar.read("exp_avg", m);
  ar.read("exp_avg_sq", v);
  ar.read("step", step);
  if (m.sizes() != a->exp_avg.sizes() || v.sizes() != a->exp_avg_sq.sizes()) {
    throw std::runtime_error("optimizer state has " + std::to_string(m.numel()) +
                             " values, the model " + std::to_string(a->exp_avg.numel()));
  }
  if (m.scalar_type() != torch::kFloat32 || v.scalar_type() != torch::kFloat32) {
    throw std::runtime_error("optimizer moments in '" + path + "' are not float32");
  }
  if (step.numel() != 1 || !c10::isIntegralType(step.scalar_type(), /*includeBool=*/false)) {
    throw std::runtime_error("optimizer step in '" + path + "' is not one integer");
  }
  a->exp_avg = m.clone();
  a->exp_avg_sq = v.clone();
  a->step = step.item<int64_t>();
}

std::string ModelSection(const Config& c) {
  Config only;
  only.model = c.model;
  return DumpConfig(only);
}

Result<CheckpointState> ReadState(const std::string& ckpt_dir) {
  const fs::path file = fs::path(ckpt_dir) / kCheckpointState;
  std::error_code size_ec;
  const std::uintmax_t state_size = fs::file_size(file, size_ec);
  if (size_ec || state_size > kMaxStateBytes) {
    return DataLoss("checkpoint '" + ckpt_dir + "': " + kCheckpointState +
                    " is unreadable or larger than " + std::to_string(kMaxStateBytes) + " bytes");
  }
  std::ifstream in(file, std::ios::binary);
  const std::string text((std::istreambuf_iterator<char>(in)), {});
  Result<CheckpointState> state = ParseCheckpointState(text);
  if (!state.ok()) return DataLoss("checkpoint '" + ckpt_dir + "': " + state.status().message());
  return state;
}

}  // namespace

Status SaveTrainingCheckpoint(const std::string& run_dir, const CheckpointSource& source) {
  const Config& config = *source.config;
  Result<CheckpointWriter> w = CheckpointWriter::Begin(run_dir, source.counters.iterations);
  if (!w.ok()) return w.status();
  const fs::path tmp(w->dir());
  CheckpointState s;
  s.version = source.version;
  s.counters = source.counters;
  s.extra = source.extra;
  int64_t num_parameters[kNumAgents];
  for (int a = 0; a < kNumAgents; ++a) {
    const AgentId id = static_cast<AgentId>(a);
    const AgentLearner& learner = *source.learners[a];
    COTRAIN_RETURN_IF_ERROR(SaveModule(*learner.model(), (tmp / CheckpointModelFile(id)).string()));
    COTRAIN_RETURN_IF_ERROR(SaveAdam(learner.adam(), (tmp / CheckpointOptimFile(id)).string()));
    s.kl_coeff[a] = learner.kl_coeff();
    s.rng_hex[a] = RngToHex(*source.rngs[a]);
    num_parameters[a] = learner.flat_params().numel();
  }
  COTRAIN_RETURN_IF_ERROR(w->WriteText(kCheckpointState, FormatCheckpointState(s, num_parameters)));
  COTRAIN_RETURN_IF_ERROR(w->WriteText(kCheckpointConfig, DumpConfig(config)));
  if (config.pool.enabled) COTRAIN_RETURN_IF_ERROR(source.pool->Save(w->dir()));
  return w->Commit();
}

Result<LoadedCheckpoint> LoadTrainingCheckpoint(const std::string& ckpt_dir, const Config& config) {
  COTRAIN_RETURN_IF_ERROR(CheckCheckpointComplete(ckpt_dir));
  const fs::path dir(ckpt_dir);
  Result<Config> saved = LoadCheckpointConfig(ckpt_dir);
  if (!saved.ok()) return DataLoss("checkpoint '" + ckpt_dir + "': " + saved.status().message());
  if (ModelSection(*saved) != ModelSection(config)) {
    return FailedPrecondition("checkpoint '" + ckpt_dir +
                              "' was written with a different model config:\n" +
                              ModelSection(*saved) + "this run has:\n" + ModelSection(config));
  }
  Result<CheckpointState> state = ReadState(ckpt_dir);
  if (!state.ok()) return state.status();
  LoadedCheckpoint out;
  try {
    for (int a = 0; a < kNumAgents; ++a) {
      const AgentId id = static_cast<AgentId>(a);
      const char* n = AgentName(id);
      auto learner = std::make_unique<AgentLearner>(id, config);
      LoadModuleChecked(*learner->model(), (dir / CheckpointModelFile(id)).string());
      learner->Flatten();
      LoadAdam(&learner->adam(), (dir / CheckpointOptimFile(id)).string());
      if (learner->adam().step < 0) {
        return DataLoss("checkpoint '" + ckpt_dir + "': negative Adam step of the " + n);
      }
      learner->set_kl_coeff(state->kl_coeff[a]);
      if (!RngFromHex(state->rng_hex[a], &out.rngs[a])) {
        return DataLoss("checkpoint '" + ckpt_dir + "': bad RNG state of the " + n);
      }
      out.learners[a] = std::move(learner);
    }
  } catch (const std::exception& e) {
    return DataLoss("checkpoint '" + ckpt_dir + "' does not match this model or is corrupt: " +
                    std::string(e.what()).substr(0, 400));
  }
  if (config.pool.enabled) {
    out.pool.emplace(config.pool, StreamSeed(config.seed, kStreamOpponentPool));
    const Status st = out.pool->Load(ckpt_dir);
    if (!st.ok() && st.code() != StatusCode::kNotFound) return st;
  }
  out.counters = state->counters;
  out.version = state->version;
  out.extra = state->extra;
  return out;
}

}  // namespace cotrain
