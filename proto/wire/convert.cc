#include "proto/wire/convert.h"

namespace cotrain::wire {
namespace {

template <class T>
void Put(const std::vector<T>& v, google::protobuf::RepeatedField<T>* out) {
  out->Reserve(static_cast<int>(v.size()));
  out->Add(v.begin(), v.end());
}

template <class T>
std::vector<T> Get(const google::protobuf::RepeatedField<T>& r) {
  return std::vector<T>(r.begin(), r.end());
}

std::string Bytes(const std::vector<uint8_t>& v) { return std::string(v.begin(), v.end()); }
std::vector<uint8_t> Bytes(const std::string& s) {
  return std::vector<uint8_t>(s.begin(), s.end());
}

void StatsToProto(const EpisodeStats& e, cotrain::v1::EpisodeStats* m) {
  m->set_observer_return(e.observer_return);
  m->set_length(e.length);
  m->set_ospa(e.ospa);
  m->set_terminated(e.terminated);
}

EpisodeStats StatsFromProto(const cotrain::v1::EpisodeStats& e) {
  EpisodeStats s;
  s.observer_return = e.observer_return();
  s.length = e.length();
  s.ospa = e.ospa();
  s.terminated = e.terminated();
  return s;
}

void TensorsToProto(const std::vector<NamedTensor>& ts,
                    google::protobuf::RepeatedPtrField<cotrain::v1::Tensor>* out) {
  for (const NamedTensor& t : ts) {
    cotrain::v1::Tensor* mt = out->Add();
    mt->set_name(t.name);
    for (int64_t d : t.shape) mt->add_shape(d);
    Put(t.data, mt->mutable_data());
  }
}

std::vector<NamedTensor> TensorsFromProto(
    const google::protobuf::RepeatedPtrField<cotrain::v1::Tensor>& ts) {
  std::vector<NamedTensor> out;
  out.reserve(ts.size());
  for (const auto& t : ts) {
    NamedTensor nt;
    nt.name = t.name();
    nt.shape.assign(t.shape().begin(), t.shape().end());
    nt.data = Get(t.data());
    out.push_back(std::move(nt));
  }
  return out;
}

}  // namespace

void ToProto(const Fragment& f, const std::string& actor_id, uint64_t sequence,
             cotrain::v1::RolloutFragment* out) {
  out->Clear();
  out->set_actor_id(actor_id);
  out->set_sequence(sequence);
  out->set_policy_version(f.policy_version);
  out->set_num_envs(f.agents[0].num_envs);
  out->set_length(f.agents[0].length);
  for (int a = 0; a < kNumAgents; ++a) {
    const AgentFragment& af = f.agents[a];
    cotrain::v1::AgentArrays* m = out->add_agents();
    m->set_agent(static_cast<cotrain::v1::Agent>(a));
    m->set_obs_dim(af.obs_dim);
    Put(af.obs, m->mutable_obs());
    Put(af.actions, m->mutable_actions());
    Put(af.logp, m->mutable_logp());
    Put(af.mean, m->mutable_mean());
    Put(af.log_std, m->mutable_log_std());
    Put(af.rewards, m->mutable_rewards());
    m->set_terminated(Bytes(af.terminated));
    m->set_truncated(Bytes(af.truncated));
    Put(af.truncated_obs, m->mutable_truncated_obs());
    Put(af.last_obs, m->mutable_last_obs());
    if (!af.trainable.empty()) m->set_trainable(Bytes(af.trainable));
  }
  for (const EpisodeStats& e : f.episodes) StatsToProto(e, out->add_episodes());
  for (const PoolEpisode& pe : f.pool_episodes) {
    cotrain::v1::PoolEpisode* m = out->add_pool_episodes();
    m->set_learner(static_cast<cotrain::v1::Agent>(pe.learner));
    m->set_snapshot_id(pe.snapshot_id);
    m->set_fixed_member(pe.fixed_member);
    StatsToProto(pe.stats, m->mutable_stats());
  }
}

Fragment FromProto(const cotrain::v1::RolloutFragment& m) {
  Fragment f;
  f.policy_version = m.policy_version();
  for (int a = 0; a < kNumAgents && a < m.agents_size(); ++a) {
    const cotrain::v1::AgentArrays& p = m.agents(a);
    AgentFragment& af = f.agents[a];
    af.agent = static_cast<AgentId>(a);
    af.num_envs = m.num_envs();
    af.length = m.length();
    af.obs_dim = p.obs_dim();
    af.obs = Get(p.obs());
    af.actions = Get(p.actions());
    af.logp = Get(p.logp());
    af.mean = Get(p.mean());
    af.log_std = Get(p.log_std());
    af.rewards = Get(p.rewards());
    af.terminated = Bytes(p.terminated());
    af.truncated = Bytes(p.truncated());
    af.truncated_obs = Get(p.truncated_obs());
    af.last_obs = Get(p.last_obs());
    af.trainable = Bytes(p.trainable());
  }
  f.episodes.reserve(m.episodes_size());
  for (const auto& e : m.episodes()) f.episodes.push_back(StatsFromProto(e));
  for (const auto& pe : m.pool_episodes()) {
    PoolEpisode p;
    p.learner = static_cast<AgentId>(pe.learner());
    p.snapshot_id = pe.snapshot_id();
    p.fixed_member = pe.fixed_member();
    p.stats = StatsFromProto(pe.stats());
    f.pool_episodes.push_back(p);
  }
  return f;
}

void ToProto(const PolicyWeights& w, cotrain::v1::WeightsUpdate* out) {
  out->Clear();
  out->set_version(w.version);
  for (int a = 0; a < kNumAgents; ++a) {
    cotrain::v1::AgentWeights* m = out->add_agents();
    m->set_agent(static_cast<cotrain::v1::Agent>(a));
    TensorsToProto(w.agents[a], m->mutable_tensors());
  }
  for (const PoolEntry& e : w.pool) {
    cotrain::v1::PoolSnapshot* m = out->add_pool();
    m->set_agent(static_cast<cotrain::v1::Agent>(e.agent));
    m->set_id(e.id);
    m->set_probability(e.probability);
    TensorsToProto(e.weights, m->mutable_tensors());
  }
}

PolicyWeights FromProto(const cotrain::v1::WeightsUpdate& m) {
  PolicyWeights w;
  w.version = m.version();
  for (int a = 0; a < kNumAgents && a < m.agents_size(); ++a) {
    w.agents[a] = TensorsFromProto(m.agents(a).tensors());
  }
  for (const auto& p : m.pool()) {
    PoolEntry e;
    e.agent = p.agent() == cotrain::v1::AGENT_TARGET ? AgentId::kTarget : AgentId::kObserver;
    e.id = p.id();
    e.probability = p.probability();
    e.weights = TensorsFromProto(p.tensors());
    w.pool.push_back(std::move(e));
  }
  return w;
}

}  // namespace cotrain::wire
