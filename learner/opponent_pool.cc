#include "learner/opponent_pool.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <type_traits>

#include "common/nn/checkpoint_layout.h"
#include "common/util/rng_hex.h"

namespace cotrain {

namespace fs = std::filesystem;

namespace {

constexpr uint32_t kMagic = 0x4c4f4f50;  // "POOL"

template <class T>
void Put(std::ostream& out, const T& v) {
  out.write(reinterpret_cast<const char*>(&v), sizeof(T));
}
template <class T>
bool Get(std::ifstream& in, T* v) {
  return static_cast<bool>(in.read(reinterpret_cast<char*>(v), sizeof(T)));
}

// One snapshot's tensors, appended to `out`.
void WriteTensors(std::ostream& out, const std::vector<NamedTensor>& ts) {
  Put(out, kMagic);
  Put(out, static_cast<uint64_t>(ts.size()));
  for (const NamedTensor& t : ts) {
    Put(out, static_cast<uint64_t>(t.name.size()));
    out.write(t.name.data(), static_cast<std::streamsize>(t.name.size()));
    Put(out, static_cast<uint64_t>(t.shape.size()));
    for (int64_t d : t.shape) Put(out, d);
    Put(out, static_cast<uint64_t>(t.data.size()));
    out.write(reinterpret_cast<const char*>(t.data.data()),
              static_cast<std::streamsize>(t.data.size() * sizeof(float)));
  }
}

// The next snapshot's tensors from `in` (the file `file`).
Result<std::vector<NamedTensor>> ReadTensors(std::ifstream& in, const fs::path& file) {
  const auto bad = [&](const std::string& what) {
    return DataLoss("'" + file.string() + "' is corrupt: " + what);
  };
  uint32_t magic = 0;
  uint64_t n = 0;
  if (!Get(in, &magic) || magic != kMagic) return bad("not an opponent pool snapshot");
  if (!Get(in, &n) || n > 4096) return bad("tensor count");
  std::vector<NamedTensor> ts(n);
  for (NamedTensor& t : ts) {
    uint64_t len = 0, dims = 0, count = 0;
    if (!Get(in, &len) || len > 4096) return bad("name length");
    t.name.resize(len);
    if (!in.read(t.name.data(), static_cast<std::streamsize>(len))) return bad("name");
    if (!Get(in, &dims) || dims > 8) return bad("rank");
    t.shape.resize(dims);
    int64_t product = 1;
    for (int64_t& d : t.shape) {
      if (!Get(in, &d) || d < 0 || d > (int64_t{1} << 30)) return bad("shape");
      product *= d;
    }
    if (!Get(in, &count) || static_cast<int64_t>(count) != product) return bad("element count");
    t.data.resize(count);
    if (!in.read(reinterpret_cast<char*>(t.data.data()),
                 static_cast<std::streamsize>(count * sizeof(float)))) {
      return bad("data");
    }
    for (float x : t.data) {
      if (!std::isfinite(x)) return bad("non-finite weight in '" + t.name + "'");
    }
  }
  return ts;
}

}  // namespace

OpponentPool::OpponentPool(const PoolConfig& config, uint64_t seed) : config_(config), rng_(seed) {}

bool OpponentPool::MaybeSnapshot(int64_t iteration, const PolicyWeights& w) {
  if (!config_.enabled || iteration <= 0 || iteration % config_.snapshot_every != 0) return false;
  for (int a = 0; a < kNumAgents; ++a) {
    PoolSnapshot s;
    s.id = next_id_[a]++;
    s.iteration = iteration;
    s.weights = w.agents[a];
    snapshots_[a].push_back(std::move(s));
    while (static_cast<int>(snapshots_[a].size()) > config_.capacity) snapshots_[a].pop_front();
  }
  return true;
}

std::vector<double> OpponentPool::Weights(AgentId opponent) const {
  const auto& list = snapshots(opponent);
  std::vector<double> w(list.size());
  double sum = 0.0;
  for (size_t i = 0; i < list.size(); ++i) {
    w[i] = std::pow(std::max(0.0, 1.0 - list[i].score), config_.priority_power);
    sum += w[i];
  }
  if (!(sum > 0.0)) {  // every snapshot beaten completely: uniform
    std::fill(w.begin(), w.end(), 1.0);
    sum = static_cast<double>(w.size());
  }
  for (double& x : w) x /= sum;
  return w;
}

double OpponentPool::BothLatestProbability() const {
  const bool any = !snapshots_[0].empty() || !snapshots_[1].empty();
  return (config_.enabled && any) ? 1.0 - config_.probability : 1.0;
}

std::vector<double> OpponentPool::SnapshotProbabilities(AgentId opponent) const {
  std::vector<double> w = Weights(opponent);
  const int with = (snapshots_[0].empty() ? 0 : 1) + (snapshots_[1].empty() ? 0 : 1);
  const double mass = (1.0 - BothLatestProbability()) / std::max(with, 1);
  for (double& x : w) x *= mass;
  return w;
}

std::vector<PoolEntry> OpponentPool::Entries(bool with_weights) const {
  std::vector<PoolEntry> out;
  if (!config_.enabled) return out;
  for (int a = 0; a < kNumAgents; ++a) {
    const AgentId id = static_cast<AgentId>(a);
    const std::vector<double> p = SnapshotProbabilities(id);
    for (size_t i = 0; i < snapshots_[a].size(); ++i) {
      PoolEntry e;
      e.agent = id;
      e.id = snapshots_[a][i].id;
      e.probability = p[i];
      if (with_weights) e.weights = snapshots_[a][i].weights;
      out.push_back(std::move(e));
    }
  }
  return out;
}

PoolChoice OpponentPool::Choose() {
  ++chosen_episodes_;
  // The same draw as the samplers' (DrawPoolChoice over Entries()), from this pool's stream.
  const PoolChoice c = DrawPoolChoice(Entries(/*with_weights=*/false), rng_.Uniform());
  if (!c.both_latest) ++pool_episodes_;
  return c;
}

const PoolSnapshot* OpponentPool::Find(AgentId agent, int64_t id) const {
  for (const PoolSnapshot& s : snapshots(agent)) {
    if (s.id == id) return &s;
  }
  return nullptr;
}

void OpponentPool::Record(AgentId learner, int64_t snapshot_id, double score) {
  for (PoolSnapshot& s : snapshots_[static_cast<int>(OtherAgent(learner))]) {
    if (s.id != snapshot_id) continue;
    const double x = std::isfinite(score) ? std::clamp(score, 0.0, 1.0) : 0.0;
    s.score = config_.score_decay * s.score + (1.0 - config_.score_decay) * x;
    ++s.episodes;
    ++recorded_episodes_;
    return;
  }
}

Status OpponentPool::Save(const std::string& ckpt_dir) const {
  const fs::path tensors = fs::path(ckpt_dir) / kCheckpointPoolTensors;
  // Serialised in memory and written by WriteFileBytes: an error names the OS reason
  // (strerror) and leaves no partial file.
  std::ostringstream bin(std::ios::binary);
  nlohmann::json j;
  j["rng"] = RngToHex(rng_);
  VisitCounters(*this, [&](const char* key, const int64_t& value, bool) { j[key] = value; });
  for (int a = 0; a < kNumAgents; ++a) {
    const AgentId id = static_cast<AgentId>(a);
    const char* n = AgentName(id);
    j["next_id"][n] = next_id_[a];
    j["snapshots"][n] = nlohmann::json::array();
    for (const PoolSnapshot& s : snapshots_[a]) {
      nlohmann::json e;
      VisitSnapshotFields(s, [&](const char* key, const auto& value) { e[key] = value; });
      j["snapshots"][n].push_back(std::move(e));
      WriteTensors(bin, s.weights);
    }
  }
  COTRAIN_RETURN_IF_ERROR(WriteFileBytes(tensors.string(), bin.str()));
  return WriteFileBytes((fs::path(ckpt_dir) / kCheckpointPoolState).string(), j.dump(2) + "\n");
}

Status OpponentPool::Load(const std::string& ckpt_dir) {
  const fs::path file = fs::path(ckpt_dir) / kCheckpointPoolState;
  std::ifstream in(file);
  if (!in) return NotFound("checkpoint '" + ckpt_dir + "' has no " + kCheckpointPoolState);
  const fs::path tensors = fs::path(ckpt_dir) / kCheckpointPoolTensors;
  std::ifstream bin(tensors, std::ios::binary);
  if (!bin)
    return DataLoss("checkpoint '" + ckpt_dir + "' has " + kCheckpointPoolState + " but no " +
                    kCheckpointPoolTensors);
  OpponentPool fresh(config_, 0);
  try {
    const nlohmann::json j = nlohmann::json::parse(in);
    if (!RngFromHex(j.at("rng").get<std::string>(), &fresh.rng_)) {
      return DataLoss("'" + file.string() + "': bad RNG state");
    }
    VisitCounters(fresh, [&](const char* key, int64_t& value, bool required) {
      value = required ? j.at(key).get<int64_t>() : j.value(key, int64_t{0});
    });
    for (int a = 0; a < kNumAgents; ++a) {
      const AgentId id = static_cast<AgentId>(a);
      const char* n = AgentName(id);
      fresh.next_id_[a] = j.at("next_id").at(n).get<int64_t>();
      for (const auto& s : j.at("snapshots").at(n)) {
        PoolSnapshot snap;
        VisitSnapshotFields(snap, [&](const char* key, auto& value) {
          value = s.at(key).template get<std::decay_t<decltype(value)>>();
        });
        if (snap.id < 0 || snap.id >= fresh.next_id_[a] ||
            !(snap.score >= 0.0 && snap.score <= 1.0)) {
          return DataLoss("'" + file.string() + "': bad snapshot " + std::to_string(snap.id) +
                          " of the " + n);
        }
        Result<std::vector<NamedTensor>> w = ReadTensors(bin, tensors);
        if (!w.ok()) return w.status();
        snap.weights = std::move(w).value();
        fresh.snapshots_[a].push_back(std::move(snap));
      }
      while (static_cast<int>(fresh.snapshots_[a].size()) > config_.capacity) {
        fresh.snapshots_[a].pop_front();
      }
    }
  } catch (const std::exception& e) {
    return DataLoss("'" + file.string() +
                    "' is unreadable: " + std::string(e.what()).substr(0, 300));
  }
  rng_ = fresh.rng_;
  for (int a = 0; a < kNumAgents; ++a) {
    snapshots_[a] = std::move(fresh.snapshots_[a]);
    next_id_[a] = fresh.next_id_[a];
  }
  pool_episodes_ = fresh.pool_episodes_;
  chosen_episodes_ = fresh.chosen_episodes_;
  recorded_episodes_ = fresh.recorded_episodes_;
  return OkStatus();
}

}  // namespace cotrain
