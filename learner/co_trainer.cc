#include "learner/co_trainer.h"

#include <algorithm>
#include <chrono>
#include <filesystem>

#include "common/nn/checkpoint_layout.h"
#include "common/nn/export.h"
#include "common/nn/frozen_policy.h"
#include "common/nn/weights.h"
#include "common/util/cpu_affinity.h"

namespace cotrain {

namespace fs = std::filesystem;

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

void CoTrainer::TallyBatch(const std::vector<Fragment>& batch,
                           std::vector<const AgentFragment*> (*frags)[kNumAgents], TrainReport* r) {
  for (AgentId a : {AgentId::kObserver, AgentId::kTarget}) {
    for (size_t k = 0; k < FixedMemberSpecs(config_, a).size(); ++k) {
      r->fixed_members.push_back({a, static_cast<int>(k), 0, 0.0});
    }
  }
  const size_t first_target_member = FixedMemberSpecs(config_, AgentId::kObserver).size();
  for (const Fragment& f : batch) {
    for (int a = 0; a < kNumAgents; ++a) (*frags)[a].push_back(&f.agents[a]);
    r->trained_steps += f.env_steps();
    counters_.episodes += static_cast<int64_t>(f.episodes.size());
    if (f.policy_version < version_) ++counters_.stale_fragments;
    for (const PoolEpisode& pe : f.pool_episodes) {
      ++r->pool_episodes;
      if (pe.fixed_member > 0) {  // a fixed member: not a snapshot to score
        const AgentId member = OtherAgent(pe.learner);
        const size_t i = (member == AgentId::kObserver ? 0 : first_target_member) +
                         static_cast<size_t>(pe.fixed_member - 1);
        if (i < r->fixed_members.size() && r->fixed_members[i].agent == member) {
          ++r->fixed_members[i].episodes;
          r->fixed_members[i].observer_return_sum += pe.stats.observer_return;
        }
        continue;
      }
      // The learner's score: its per-step reward mean mapped to [0, 1] (r_O for the observer,
      // 1 + r_T = 1 - r_O for the target).
      const double r_o = pe.stats.length > 0 ? pe.stats.observer_return / pe.stats.length : 0.0;
      pool_.Record(pe.learner, pe.snapshot_id, pe.learner == AgentId::kObserver ? r_o : 1.0 - r_o);
    }
  }
}

TrainReport CoTrainer::Train(const std::vector<Fragment>& batch) {
  const auto start = std::chrono::steady_clock::now();
  TrainReport r;
  std::vector<const AgentFragment*> frags[kNumAgents];
  TallyBatch(batch, &frags, &r);
  r.local_steps = r.trained_steps;
  int64_t fragments = static_cast<int64_t>(batch.size());
  if (group_ != nullptr) {
    double counts[kExchangeSlots] = {};
    counts[kExchangeSteps] = static_cast<double>(r.trained_steps);
    counts[kExchangeFragments] = static_cast<double>(batch.size());
    r.status = ExchangeIteration(counts);
    if (!r.status.ok()) return r;
    if (counts[kExchangeStops] > 0) {
      r.peer_stopped = true;
      r.peer_failed = counts[kExchangeFailures] > 0;
      return r;
    }
    r.trained_steps = static_cast<int64_t>(counts[kExchangeSteps]);
    fragments = static_cast<int64_t>(counts[kExchangeFragments]);
  }
  const double lr = CurrentLr();
  // A frozen agent (config.frozen) acts with a fixed policy in the samplers and is never
  // updated: its learner, optimizer and RNG stream stay as they are and its stats stay zero.
  const bool train[kNumAgents] = {!IsFrozen(config_, AgentId::kObserver),
                                  !IsFrozen(config_, AgentId::kTarget)};
  for (int a = 0; a < kNumAgents; ++a) r.trained[a] = train[a] && r.trained_steps > 0;
  if (r.trained_steps > 0) {
    AgentUpdatePlan plan;
    for (int a = 0; a < kNumAgents; ++a) plan.train[a] = train[a];
    plan.help = config_.train.num_threads >= 2;
    plan.with_group = group_ != nullptr;
    plan.cpu = pinned_cpu();
    AgentLearner* learners[kNumAgents] = {learners_[0].get(), learners_[1].get()};
    RunAgentUpdates(plan, learners, rngs_, frags, lr, cpus_, r.agents, &pinning_);
  }
  for (int a = 0; a < kNumAgents; ++a) {
    if (r.status.ok() && r.trained[a]) r.status = learners_[a]->group_error();
  }
  counters_.env_steps += r.trained_steps;
  counters_.fragments += fragments;
  ++counters_.iterations;
  r.version = ++version_;
  r.pool_snapshot = pool_.MaybeSnapshot(counters_.iterations, LatestWeights());
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  return r;
}

Status CoTrainer::ExchangeIteration(double* counts) {
  return group_->control->SumDoubles(counts, kExchangeSlots);
}

Status CoTrainer::AnnounceStop(bool failed) {
  if (group_ == nullptr) return OkStatus();
  double counts[kExchangeSlots] = {};
  counts[kExchangeStops] = 1.0;
  counts[kExchangeFailures] = failed ? 1.0 : 0.0;
  return ExchangeIteration(counts);
}

void CoTrainer::SetGroup(LearnerGroup* group) {
  group_ = group;
  cpus_ = AllowedCpus();
  for (int a = 0; a < kNumAgents; ++a) {
    learners_[a]->set_channel(group ? group->agents[a].get() : nullptr);
  }
}

namespace {

// FNV-1a, as two exact doubles of 32 bits each.
void HashHalves(const std::string& text, double* out) {
  uint64_t h = 1469598103934665603ull;
  for (const unsigned char ch : text) h = (h ^ ch) * 1099511628211ull;
  out[0] = static_cast<double>(h >> 32);
  out[1] = static_cast<double>(h & 0xffffffffull);
}

// Compares this rank's `n` values with rank 0's (collective: every rank calls it with the same
// n). On success `ranks` names the ranks whose values differ, as "1, 3" ("" when none).
Status RanksDifferingFromZero(CollectiveChannel& ch, const double* mine, int n,
                              std::string* ranks) {
  std::vector<double> zero(mine, mine + n);
  COTRAIN_RETURN_IF_ERROR(ch.BroadcastDoubles(zero.data(), n));
  std::vector<double> differ(static_cast<size_t>(ch.world_size()), 0.0);
  differ[static_cast<size_t>(ch.rank())] = std::equal(mine, mine + n, zero.begin()) ? 0.0 : 1.0;
  COTRAIN_RETURN_IF_ERROR(ch.SumDoubles(differ.data(), static_cast<int64_t>(differ.size())));
  ranks->clear();
  for (size_t i = 0; i < differ.size(); ++i) {
    if (differ[i] == 0.0) continue;
    if (!ranks->empty()) *ranks += ", ";
    *ranks += std::to_string(i);
  }
  return OkStatus();
}

}  // namespace

Status CoTrainer::SyncFromRankZero() {
  if (group_ == nullptr) return OkStatus();
  CollectiveChannel& ch = *group_->control;
  double hash[2];
  Config compared = config_;
  compared.train.num_threads = 0;  // a rank's own business: its machine's cores
  HashHalves(DumpConfig(compared), hash);
  std::string ranks;
  COTRAIN_RETURN_IF_ERROR(RanksDifferingFromZero(ch, hash, 2, &ranks));
  if (!ranks.empty()) {
    return FailedPrecondition("learner ranks " + ranks +
                              " run another config than rank 0 (every rank must be given the "
                              "same config file, --steps and --seed)");
  }
  for (int a = 0; a < kNumAgents; ++a) {
    AgentLearner& l = *learners_[a];
    COTRAIN_RETURN_IF_ERROR(
        ch.BroadcastFloats(l.flat_params().data_ptr<float>(), l.flat_params().numel()));
    FlatAdamState& adam = l.adam();
    COTRAIN_RETURN_IF_ERROR(
        ch.BroadcastFloats(adam.exp_avg.data_ptr<float>(), adam.exp_avg.numel()));
    COTRAIN_RETURN_IF_ERROR(
        ch.BroadcastFloats(adam.exp_avg_sq.data_ptr<float>(), adam.exp_avg_sq.numel()));
    ValueNet& vf = l.model()->vf;
    double scalars[5] = {static_cast<double>(adam.step), l.kl_coeff(), vf->ret_mean_value(),
                         vf->ret_std_value(), vf->ret_updates.item<double>()};
    COTRAIN_RETURN_IF_ERROR(ch.BroadcastDoubles(scalars, 5));
    adam.step = static_cast<int64_t>(scalars[0]);
    l.set_kl_coeff(scalars[1]);
    torch::NoGradGuard ng;  // the statistics as they are: the weights above already match them
    vf->ret_mean.fill_(scalars[2]);
    vf->ret_std.fill_(scalars[3]);
    vf->ret_updates.fill_(scalars[4]);
  }
  std::vector<double> c;
  VisitCounters(counters_, [&](const char*, int64_t v) { c.push_back(static_cast<double>(v)); });
  c.push_back(static_cast<double>(version_));
  COTRAIN_RETURN_IF_ERROR(ch.BroadcastDoubles(c.data(), static_cast<int64_t>(c.size())));
  size_t i = 0;
  VisitCounters(counters_, [&](const char*, int64_t& v) { v = static_cast<int64_t>(c[i++]); });
  version_ = static_cast<int64_t>(c[i]);
  return OkStatus();
}

Status CoTrainer::VerifyIdenticalWeights() {
  if (group_ == nullptr) return OkStatus();
  CollectiveChannel& ch = *group_->control;
  // A checksum, not a proof: a plain and a position-weighted sum in double. A changed value moves
  // the first; a swap of two different values moves the second unless their positions are a
  // multiple of 1021 apart (the weights (i % 1021) + 1 repeat), or the change is below the sums'
  // rounding. Equal weights give equal sums bit for bit (the same order on every rank).
  double mine[2 * kNumAgents] = {0, 0, 0, 0};
  for (int a = 0; a < kNumAgents; ++a) {
    const AgentLearner& l = *learners_[a];
    const float* p = l.flat_params().data_ptr<float>();
    const int64_t n = l.flat_params().numel();
    for (int64_t i = 0; i < n; ++i) {
      mine[2 * a] += p[i];
      mine[2 * a + 1] += p[i] * static_cast<double>((i % 1021) + 1);
    }
  }
  std::string ranks;
  COTRAIN_RETURN_IF_ERROR(RanksDifferingFromZero(ch, mine, 2 * kNumAgents, &ranks));
  if (!ranks.empty()) {
    return FailedPrecondition("the weights of learner ranks " + ranks +
                              " differ from rank 0's at version " + std::to_string(version_) +
                              " (a rank updated on its own); stopping: resume with --resume");
  }
  return OkStatus();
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

Status CoTrainer::SaveCheckpoint(const std::string& run_dir, const RunCounters& extra) const {
  CheckpointSource source;
  source.config = &config_;
  for (int a = 0; a < kNumAgents; ++a) {
    source.learners[a] = learners_[a].get();
    source.rngs[a] = &rngs_[a];
  }
  source.pool = &pool_;
  source.counters = counters_;
  source.version = version_;
  source.extra = extra;
  return SaveTrainingCheckpoint(run_dir, source);
}

Status CoTrainer::LoadCheckpoint(const std::string& ckpt_dir, RunCounters* extra) {
  Result<LoadedCheckpoint> loaded = LoadTrainingCheckpoint(ckpt_dir, config_);
  if (!loaded.ok()) return loaded.status();  // this trainer is unchanged
  for (int a = 0; a < kNumAgents; ++a) {
    learners_[a] = std::move(loaded->learners[a]);
    rngs_[a] = loaded->rngs[a];
  }
  if (loaded->pool) pool_ = std::move(*loaded->pool);
  counters_ = loaded->counters;
  version_ = loaded->version;
  SetGroup(group_);  // the loaded learners join the group too
  if (extra) *extra = std::move(loaded->extra);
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
    // ExportPolicy writes atomically (WriteFileAtomically).
    COTRAIN_RETURN_IF_ERROR(
        ExportPolicy(pi, id, config_, counters_.env_steps, version_, file.string()));
  }
  return OkStatus();
}

}  // namespace cotrain
