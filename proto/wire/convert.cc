#include "proto/wire/convert.h"

#include <cstring>

namespace cotrain::wire {
namespace {

using google::protobuf::RepeatedField;

// The wire field of each array that VisitArrays names, by that name: the one place that maps an
// AgentFragment array to its cotrain.v1.AgentArrays field.
struct FloatField {
  const char* name;
  RepeatedField<float>* (*mutable_field)(cotrain::v1::AgentArrays&);
  const RepeatedField<float>& (*field)(const cotrain::v1::AgentArrays&);
};
struct BytesField {
  const char* name;
  std::string* (*mutable_field)(cotrain::v1::AgentArrays&);
  const std::string& (*field)(const cotrain::v1::AgentArrays&);
};
// The field named f: its name and its accessors, written once.
// clang-format off
#define COTRAIN_WIRE_FIELD(f)                                                \
  {#f, [](cotrain::v1::AgentArrays& m) { return m.mutable_##f(); },          \
   [](const cotrain::v1::AgentArrays& m) -> const auto& { return m.f(); }}
// clang-format on
const FloatField kFloatFields[] = {
    COTRAIN_WIRE_FIELD(obs),           COTRAIN_WIRE_FIELD(actions),  COTRAIN_WIRE_FIELD(logp),
    COTRAIN_WIRE_FIELD(mean),          COTRAIN_WIRE_FIELD(log_std),  COTRAIN_WIRE_FIELD(rewards),
    COTRAIN_WIRE_FIELD(truncated_obs), COTRAIN_WIRE_FIELD(last_obs),
};
const BytesField kBytesFields[] = {
    COTRAIN_WIRE_FIELD(terminated),
    COTRAIN_WIRE_FIELD(truncated),
    COTRAIN_WIRE_FIELD(trainable),
};
#undef COTRAIN_WIRE_FIELD

template <class Table>
const auto* Find(const Table& table, const char* name) {
  for (const auto& f : table) {
    if (std::strcmp(f.name, name) == 0) return &f;
  }
  return static_cast<decltype(&table[0])>(nullptr);
}

template <class T>
void Put(const std::vector<T>& v, google::protobuf::RepeatedField<T>* out) {
  out->Reserve(static_cast<int>(v.size()));
  out->Add(v.begin(), v.end());
}

template <class T>
std::vector<T> Get(const google::protobuf::RepeatedField<T>& r) {
  return std::vector<T>(r.begin(), r.end());
}

std::vector<uint8_t> Bytes(const std::string& s) {
  return std::vector<uint8_t>(s.begin(), s.end());
}

// One array of VisitArrays into / out of its wire field (none: the array is not sent).
void PutArray(const char* name, const std::vector<float>& v, cotrain::v1::AgentArrays* m) {
  if (const FloatField* f = Find(kFloatFields, name)) Put(v, f->mutable_field(*m));
}
void PutArray(const char* name, const std::vector<uint8_t>& v, cotrain::v1::AgentArrays* m) {
  if (const BytesField* f = Find(kBytesFields, name)) {
    f->mutable_field(*m)->assign(v.begin(), v.end());
  }
}
void GetArray(const cotrain::v1::AgentArrays& m, const char* name, std::vector<float>* v) {
  if (const FloatField* f = Find(kFloatFields, name)) *v = Get(f->field(m));
}
void GetArray(const cotrain::v1::AgentArrays& m, const char* name, std::vector<uint8_t>* v) {
  if (const BytesField* f = Find(kBytesFields, name)) *v = Bytes(f->field(m));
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

const RepeatedField<float>* WireFloats(const cotrain::v1::AgentArrays& m, const char* name) {
  const FloatField* f = Find(kFloatFields, name);
  return f != nullptr ? &f->field(m) : nullptr;
}

const std::string* WireBytes(const cotrain::v1::AgentArrays& m, const char* name) {
  const BytesField* f = Find(kBytesFields, name);
  return f != nullptr ? &f->field(m) : nullptr;
}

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
    VisitArrays(af, [&](const char* name, const auto& values, const ArrayShape&, const char*) {
      PutArray(name, values, m);
    });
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
    VisitArrays(af, [&](const char* name, auto& values, const ArrayShape&, const char*) {
      GetArray(p, name, &values);
    });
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
