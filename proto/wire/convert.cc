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
std::vector<uint8_t> Bytes(const std::string& s) { return std::vector<uint8_t>(s.begin(), s.end()); }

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
  }
  for (const EpisodeStats& e : f.episodes) {
    cotrain::v1::EpisodeStats* m = out->add_episodes();
    m->set_observer_return(e.observer_return);
    m->set_length(e.length);
    m->set_ospa(e.ospa);
    m->set_terminated(e.terminated);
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
  }
  f.episodes.reserve(m.episodes_size());
  for (const auto& e : m.episodes()) {
    EpisodeStats s;
    s.observer_return = e.observer_return();
    s.length = e.length();
    s.ospa = e.ospa();
    s.terminated = e.terminated();
    f.episodes.push_back(s);
  }
  return f;
}

void ToProto(const PolicyWeights& w, cotrain::v1::WeightsUpdate* out) {
  out->Clear();
  out->set_version(w.version);
  for (int a = 0; a < kNumAgents; ++a) {
    cotrain::v1::AgentWeights* m = out->add_agents();
    m->set_agent(static_cast<cotrain::v1::Agent>(a));
    for (const NamedTensor& t : w.agents[a]) {
      cotrain::v1::Tensor* mt = m->add_tensors();
      mt->set_name(t.name);
      for (int64_t d : t.shape) mt->add_shape(d);
      Put(t.data, mt->mutable_data());
    }
  }
}

PolicyWeights FromProto(const cotrain::v1::WeightsUpdate& m) {
  PolicyWeights w;
  w.version = m.version();
  for (int a = 0; a < kNumAgents && a < m.agents_size(); ++a) {
    for (const auto& t : m.agents(a).tensors()) {
      NamedTensor nt;
      nt.name = t.name();
      nt.shape.assign(t.shape().begin(), t.shape().end());
      nt.data = Get(t.data());
      w.agents[a].push_back(std::move(nt));
    }
  }
  return w;
}

}  // namespace cotrain::wire
