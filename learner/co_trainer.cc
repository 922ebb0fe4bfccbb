#include "learner/co_trainer.h"

#include <unistd.h>

#include <chrono>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <sstream>
#include <thread>

#include "common/nn/checkpoint_files.h"
#include "common/nn/export.h"
#include "common/nn/frozen_policy.h"
#include "common/nn/weights.h"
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

}  // namespace

CoTrainer::CoTrainer(const Config& config)
    : config_(config), pool_(config.pool, StreamSeed(config.seed, kStreamOpponentPool)) {
  // The initial weights come from config.seed; LibTorch's global generator is left as it was.
  const ScopedTorchSeed init_seed(config.seed);
  for (int a = 0; a < kNumAgents; ++a) {
    learners_[a] = std::make_unique<AgentLearner>(static_cast<AgentId>(a), config_);
    rngs_[a].Seed(
        StreamSeed(config.seed, a == 0 ? kStreamTrainerObserverBatch : kStreamTrainerTargetBatch));
  }
}

CoTrainer::~CoTrainer() = default;

double CoTrainer::CurrentLr() const {
  if (!config_.ppo.lr_anneal) return config_.ppo.lr;
  const double frac = 1.0 - static_cast<double>(counters_.env_steps) /
                                static_cast<double>(config_.train.total_steps);
  return config_.ppo.lr * std::max(frac, 0.0) + 1e-12;
}

TrainReport CoTrainer::Train(const std::vector<Fragment>& batch) {
  const auto start = std::chrono::steady_clock::now();
  TrainReport r;
  for (AgentId a : {AgentId::kObserver, AgentId::kTarget}) {
    for (size_t k = 0; k < FixedMemberSpecs(config_, a).size(); ++k) {
      r.fixed_members.push_back({a, static_cast<int>(k), 0, 0.0});
    }
  }
  const size_t first_target_member = FixedMemberSpecs(config_, AgentId::kObserver).size();
  std::vector<const AgentFragment*> frags[kNumAgents];
  for (const Fragment& f : batch) {
    for (int a = 0; a < kNumAgents; ++a) frags[a].push_back(&f.agents[a]);
    r.trained_steps += f.env_steps();
    counters_.episodes += static_cast<int64_t>(f.episodes.size());
    if (f.policy_version < version_) ++counters_.stale_fragments;
    for (const PoolEpisode& pe : f.pool_episodes) {
      ++r.pool_episodes;
      if (pe.fixed >= 0) {  // a fixed member: not a snapshot to score
        const AgentId member = OtherAgent(pe.learner);
        const size_t i = (member == AgentId::kObserver ? 0 : first_target_member) +
                         static_cast<size_t>(pe.fixed);
        if (i < r.fixed_members.size() && r.fixed_members[i].agent == member) {
          ++r.fixed_members[i].episodes;
          r.fixed_members[i].observer_return_sum += pe.stats.observer_return;
        }
        continue;
      }
      // The learner's score: its per-step reward mean mapped to [0, 1] (r_O for the observer,
      // 1 + r_T = 1 - r_O for the target).
      const double r_o = pe.stats.length > 0 ? pe.stats.observer_return / pe.stats.length : 0.0;
      pool_.Record(pe.learner, pe.snapshot_id, pe.learner == AgentId::kObserver ? r_o : 1.0 - r_o);
    }
  }
  const double lr = CurrentLr();
  // A frozen agent (config.frozen) acts with a fixed policy in the samplers and is never
  // updated: its learner, optimizer and RNG stream stay as they are and its stats stay zero.
  const bool train[kNumAgents] = {!IsFrozen(config_, AgentId::kObserver),
                                  !IsFrozen(config_, AgentId::kTarget)};
  for (int a = 0; a < kNumAgents; ++a) r.trained[a] = train[a] && r.trained_steps > 0;
  if (r.trained_steps > 0) {
    if (config_.train.num_threads >= 2 && train[0] && train[1]) {
      std::thread other(
          [&] { r.agents[1] = learners_[1]->Train(frags[1], lr, rngs_[1], frags[0]); });
      r.agents[0] = learners_[0]->Train(frags[0], lr, rngs_[0], frags[1]);
      other.join();
    } else {
      for (int a = 0; a < kNumAgents; ++a) {
        if (train[a]) r.agents[a] = learners_[a]->Train(frags[a], lr, rngs_[a], frags[1 - a]);
      }
    }
  }
  counters_.env_steps += r.trained_steps;
  counters_.fragments += static_cast<int64_t>(batch.size());
  ++counters_.iterations;
  r.version = ++version_;
  r.pool_snapshot = pool_.MaybeSnapshot(counters_.iterations, LatestWeights());
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return r;
}

PolicyWeights CoTrainer::LatestWeights() const {
  PolicyWeights w;
  w.version = version_;
  for (int a = 0; a < kNumAgents; ++a)
    w.agents[a] = ModuleToNamedTensors(*learners_[a]->model()->pi);
  return w;
}

PolicyWeights CoTrainer::Weights() const {
  PolicyWeights w = LatestWeights();
  w.pool = pool_.Entries();
  return w;
}

Status CoTrainer::SaveCheckpoint(const std::string& run_dir, const ExtraCounters& extra) const {
  Result<CheckpointWriter> w = CheckpointWriter::Begin(run_dir, counters_.iterations);
  if (!w.ok()) return w.status();
  const fs::path tmp(w->dir());
  for (int a = 0; a < kNumAgents; ++a) {
    const AgentId id = static_cast<AgentId>(a);
    COTRAIN_RETURN_IF_ERROR(
        SaveModule(*learners_[a]->model(), (tmp / CheckpointModelFile(id)).string()));
    COTRAIN_RETURN_IF_ERROR(
        SaveAdam(learners_[a]->adam(), (tmp / CheckpointOptimFile(id)).string()));
  }
  CheckpointState s;
  s.version = version_;
  s.env_steps = counters_.env_steps;
  s.iterations = counters_.iterations;
  s.episodes = counters_.episodes;
  s.fragments = counters_.fragments;
  s.stale_fragments = counters_.stale_fragments;
  int64_t num_parameters[kNumAgents];
  for (int a = 0; a < kNumAgents; ++a) {
    s.kl_coeff[a] = learners_[a]->kl_coeff();
    s.rng_hex[a] = RngToHex(rngs_[a]);
    num_parameters[a] = learners_[a]->flat_params().numel();
  }
  s.extra = extra;
  COTRAIN_RETURN_IF_ERROR(w->WriteText(kCheckpointState, FormatCheckpointState(s, num_parameters)));
  COTRAIN_RETURN_IF_ERROR(w->WriteText(kCheckpointConfig, DumpConfig(config_)));
  if (config_.pool.enabled) COTRAIN_RETURN_IF_ERROR(pool_.Save(w->dir()));
  return w->Commit();
}

Result<std::string> CoTrainer::LatestCheckpoint(const std::string& run_dir) {
  return LatestCheckpointDir(run_dir);
}

Status CoTrainer::LoadCheckpoint(const std::string& ckpt_dir, ExtraCounters* extra) {
  COTRAIN_RETURN_IF_ERROR(CheckCheckpointComplete(ckpt_dir));
  const fs::path dir(ckpt_dir);
  Result<Config> saved = LoadCheckpointConfig(ckpt_dir);
  if (!saved.ok()) return DataLoss("checkpoint '" + ckpt_dir + "': " + saved.status().message());
  if (ModelSection(*saved) != ModelSection(config_)) {
    return FailedPrecondition("checkpoint '" + ckpt_dir +
                              "' was written with a different model config:\n" +
                              ModelSection(*saved) + "this run has:\n" + ModelSection(config_));
  }
  std::error_code size_ec;
  const std::uintmax_t state_size = fs::file_size(dir / kCheckpointState, size_ec);
  if (size_ec || state_size > kMaxStateBytes) {
    return DataLoss("checkpoint '" + ckpt_dir + "': " + kCheckpointState +
                    " is unreadable or larger than " + std::to_string(kMaxStateBytes) + " bytes");
  }
  std::ifstream in(dir / kCheckpointState, std::ios::binary);
  const std::string text((std::istreambuf_iterator<char>(in)), {});
  Result<CheckpointState> state = ParseCheckpointState(text);
  if (!state.ok()) return DataLoss("checkpoint '" + ckpt_dir + "': " + state.status().message());
  // Load into fresh learners first, so that a failure leaves this trainer unchanged.
  std::unique_ptr<AgentLearner> fresh[kNumAgents];
  Rng rngs[kNumAgents];
  try {
    for (int a = 0; a < kNumAgents; ++a) {
      const AgentId id = static_cast<AgentId>(a);
      const char* n = AgentName(id);
      fresh[a] = std::make_unique<AgentLearner>(id, config_);
      LoadModuleChecked(*fresh[a]->model(), (dir / CheckpointModelFile(id)).string());
      fresh[a]->Flatten();
      LoadAdam(&fresh[a]->adam(), (dir / CheckpointOptimFile(id)).string());
      if (fresh[a]->adam().step < 0) {
        return DataLoss("checkpoint '" + ckpt_dir + "': negative Adam step of the " + n);
      }
      fresh[a]->set_kl_coeff(state->kl_coeff[a]);
      if (!RngFromHex(state->rng_hex[a], &rngs[a])) {
        return DataLoss("checkpoint '" + ckpt_dir + "': bad RNG state of the " + n);
      }
    }
  } catch (const std::exception& e) {
    return DataLoss("checkpoint '" + ckpt_dir + "' does not match this model or is corrupt: " +
                    std::string(e.what()).substr(0, 400));
  }
  OpponentPool pool(config_.pool, StreamSeed(config_.seed, kStreamOpponentPool));
  if (config_.pool.enabled) {
    const Status st = pool.Load(ckpt_dir);
    if (!st.ok() && st.code() != StatusCode::kNotFound) return st;
  }
  for (int a = 0; a < kNumAgents; ++a) {
    learners_[a] = std::move(fresh[a]);
    rngs_[a] = rngs[a];
  }
  if (config_.pool.enabled) pool_ = std::move(pool);
  counters_.env_steps = state->env_steps;
  counters_.iterations = state->iterations;
  counters_.episodes = state->episodes;
  counters_.fragments = state->fragments;
  counters_.stale_fragments = state->stale_fragments;
  version_ = state->version;
  if (extra) *extra = state->extra;
  return OkStatus();
}

Status CoTrainer::Export(const std::string& out_dir) const {
  std::error_code ec;
  fs::create_directories(out_dir, ec);
  if (ec) return Internal("cannot create '" + out_dir + "': " + ec.message());
  for (int a = 0; a < kNumAgents; ++a) {
    const AgentId id = static_cast<AgentId>(a);
    // A frozen agent's network was never trained: exporting it would pass it off as a policy.
    if (IsFrozen(config_, id)) {
      continue;
    }
    GaussianPolicy pi = learners_[a]->model()->pi;
    const fs::path file = fs::path(out_dir) / (std::string(AgentName(id)) + ".pt");
    const fs::path tmp = fs::path(out_dir) / (std::string(".") + AgentName(id) + ".pt.tmp");
    COTRAIN_RETURN_IF_ERROR(
        ExportPolicy(pi, id, config_, counters_.env_steps, version_, tmp.string()));
    fs::rename(tmp, file, ec);
    if (ec) return Internal("cannot rename '" + tmp.string() + "': " + ec.message());
  }
  return OkStatus();
}

}  // namespace cotrain
