#include "learner/server/validate.h"

#include <grpcpp/support/status.h>

#include <cmath>
#include <sstream>
#include <type_traits>

#include "common/env/vector_env.h"
#include "proto/wire/convert.h"

namespace cotrain::server {
namespace {

using google::protobuf::RepeatedField;

std::string Where(const cotrain::v1::RolloutFragment& m) {
  std::ostringstream o;
  o << "fragment " << m.sequence() << " of actor '" << m.actor_id() << "'";
  return o.str();
}

Status CheckCount(const std::string& where, const char* agent, const char* field, size_t got,
                  size_t want) {
  if (got == want) return OkStatus();
  std::ostringstream o;
  o << where << ": " << agent << "." << field << " has " << got << " values, expected " << want;
  return InvalidArgument(o.str());
}

Status CheckFinite(const std::string& where, const char* agent, const char* field,
                   const RepeatedField<float>& v) {
  for (int i = 0; i < v.size(); ++i) {
    if (!std::isfinite(v.Get(i))) {
      std::ostringstream o;
      o << where << ": " << agent << "." << field << "[" << i << "] is not finite (" << v.Get(i)
        << ")";
      return InvalidArgument(o.str());
    }
  }
  return OkStatus();
}

}  // namespace

ExpectedShapes ShapesFor(const Config& config, int num_envs) {
  ExpectedShapes s;
  s.num_envs = num_envs;
  s.fragment_length = config.train.fragment_length;
  s.obs_dim[0] = ObsDim(AgentId::kObserver);
  s.obs_dim[1] = ObsDim(AgentId::kTarget);
  s.max_episode_steps = config.env.max_steps();
  s.fixed_members[0] = static_cast<int>(config.pool.fixed_observers.size());
  s.fixed_members[1] = static_cast<int>(config.pool.fixed_targets.size());
  return s;
}

size_t FragmentBytesEstimate(const ExpectedShapes& s) {
  size_t bytes = 1024;
  for (int a = 0; a < 2; ++a) {
    // Every array at its largest (truncated_obs with every step truncated, trainable sent), 4
    // bytes a float and 1 a flag, plus the framing of the agent's message.
    const ArrayDims d{s.num_envs, s.fragment_length, s.obs_dim[a],
                      static_cast<size_t>(s.num_envs) * s.fragment_length};
    VisitArrays(AgentFragment{}, [&](const char*, const auto& values, const ArrayShape& shape,
                                     const char*) { bytes += sizeof(values[0]) * shape.Count(d); });
    bytes += 64;
  }
  return bytes;
}

Status ValidateHello(const cotrain::v1::HelloRequest& m, const Config& config,
                     size_t max_message_bytes) {
  if (m.protocol_version() != kProtocolVersion) {
    std::ostringstream o;
    o << "protocol version " << m.protocol_version() << " is not supported: this learner speaks "
      << kProtocolVersion;
    return FailedPrecondition(o.str());
  }
  if (m.num_envs() < 1 || m.num_envs() > kMaxEnvsPerActor) {
    std::ostringstream o;
    o << "num_envs " << m.num_envs() << " is out of range [1, " << kMaxEnvsPerActor << "]";
    return InvalidArgument(o.str());
  }
  const size_t bytes = FragmentBytesEstimate(ShapesFor(config, m.num_envs()));
  if (bytes > max_message_bytes) {
    std::ostringstream o;
    o << "num_envs " << m.num_envs() << " x fragment_length " << config.train.fragment_length
      << " makes fragments of up to " << bytes << " bytes, over the message limit of "
      << max_message_bytes << " bytes (service.max_message_mb)";
    return InvalidArgument(o.str());
  }
  return OkStatus();
}

Status ValidateFragment(const cotrain::v1::RolloutFragment& m, const ExpectedShapes* expected,
                        int64_t current_version, size_t max_message_bytes) {
  const std::string where = Where(m);
  if (expected == nullptr) {
    return FailedPrecondition(where + ": unknown actor id '" + m.actor_id() +
                              "' (call Hello first; the learner may have restarted)");
  }
  const ExpectedShapes& s = *expected;
  const size_t size = m.ByteSizeLong();
  if (size > max_message_bytes) {
    std::ostringstream o;
    o << where << ": " << size << " bytes is over the message limit of " << max_message_bytes;
    return InvalidArgument(o.str());
  }
  if (m.num_envs() != s.num_envs || m.length() != s.fragment_length) {
    std::ostringstream o;
    o << where << ": shape " << m.length() << " steps x " << m.num_envs() << " envs, expected "
      << s.fragment_length << " x " << s.num_envs;
    return InvalidArgument(o.str());
  }
  if (m.policy_version() < 0 || m.policy_version() > current_version) {
    std::ostringstream o;
    o << where << ": policy_version " << m.policy_version() << " is outside [0, " << current_version
      << "] (the learner's current version)";
    return InvalidArgument(o.str());
  }
  if (m.agents_size() != 2) {
    std::ostringstream o;
    o << where << ": " << m.agents_size() << " agent arrays, expected 2 (observer, target)";
    return InvalidArgument(o.str());
  }
  if (!std::isfinite(m.sample_seconds()) || m.sample_seconds() < 0) {
    return InvalidArgument(where + ": sample_seconds is not a finite non-negative number");
  }
  const size_t steps = static_cast<size_t>(s.num_envs) * s.fragment_length;
  for (int a = 0; a < 2; ++a) {
    const cotrain::v1::AgentArrays& g = m.agents(a);
    const char* name = AgentName(static_cast<AgentId>(a));
    if (static_cast<int>(g.agent()) != a) {
      return InvalidArgument(where + ": agent arrays out of order, position " + std::to_string(a) +
                             " must be " + name);
    }
    if (g.obs_dim() != s.obs_dim[a]) {
      std::ostringstream o;
      o << where << ": " << name << ".obs_dim is " << g.obs_dim() << ", expected " << s.obs_dim[a];
      return InvalidArgument(o.str());
    }
    // Every array's size, as VisitArrays gives it (so terminated, truncated and a non-empty
    // trainable have `steps` bytes below). The truncated steps are counted in the flags before
    // these are checked for 0/1.
    ArrayDims dims{s.num_envs, s.fragment_length, s.obs_dim[a], 0};
    for (char t : g.truncated()) dims.truncated_steps += t != 0;
    Status sizes = OkStatus();
    wire::VisitWireArrays(g, [&](const char* field, const ArrayShape& shape, const auto* values) {
      const size_t got = values != nullptr ? static_cast<size_t>(values->size()) : 0;
      if (!sizes.ok() || (shape.optional && got == 0)) return;
      sizes = CheckCount(where, name, field, got, shape.Count(dims));
    });
    COTRAIN_RETURN_IF_ERROR(sizes);
    for (size_t i = 0; i < steps; ++i) {
      const unsigned char te = static_cast<unsigned char>(g.terminated()[i]);
      const unsigned char tr = static_cast<unsigned char>(g.truncated()[i]);
      if (te > 1 || tr > 1 || (te && tr)) {
        std::ostringstream o;
        o << where << ": " << name << " flags at step " << i << " are terminated=" << int(te)
          << " truncated=" << int(tr) << "; each must be 0 or 1 and not both";
        return InvalidArgument(o.str());
      }
    }
    if (a == 1 &&
        (g.terminated() != m.agents(0).terminated() || g.truncated() != m.agents(0).truncated())) {
      return InvalidArgument(where + ": observer and target episode flags differ");
    }
    Status finite = OkStatus();
    wire::VisitWireArrays(g, [&](const char* field, const ArrayShape&, const auto* values) {
      if constexpr (std::is_same_v<std::decay_t<decltype(*values)>, RepeatedField<float>>) {
        if (finite.ok() && values != nullptr) finite = CheckFinite(where, name, field, *values);
      }
    });
    COTRAIN_RETURN_IF_ERROR(finite);
    if (!g.trainable().empty()) {
      for (size_t i = 0; i < steps; ++i) {
        const unsigned char t = static_cast<unsigned char>(g.trainable()[i]);
        if (t > 1) {
          std::ostringstream o;
          o << where << ": " << name << ".trainable[" << i << "] is " << int(t)
            << ", must be 0 or 1";
          return InvalidArgument(o.str());
        }
        if (a == 1 && t == 0 && !m.agents(0).trainable().empty() &&
            m.agents(0).trainable()[i] == 0) {
          std::ostringstream o;
          o << where << ": step " << i << " is untrainable for both agents (at most one agent "
            << "plays a pool snapshot)";
          return InvalidArgument(o.str());
        }
      }
    }
  }
  if (static_cast<size_t>(m.episodes_size()) + static_cast<size_t>(m.pool_episodes_size()) >
      steps) {
    return InvalidArgument(where + ": more finished episodes than steps");
  }
  const auto check_stats = [&](const cotrain::v1::EpisodeStats& e, const char* kind, int i) {
    if (!std::isfinite(e.observer_return()) || !std::isfinite(e.ospa()) || e.length() < 1 ||
        e.length() > s.max_episode_steps) {
      std::ostringstream o;
      o << where << ": " << kind << " " << i << " has return " << e.observer_return() << ", ospa "
        << e.ospa() << ", length " << e.length() << " (length must be in [1, "
        << s.max_episode_steps << "], numbers finite)";
      return InvalidArgument(o.str());
    }
    return OkStatus();
  };
  for (int i = 0; i < m.episodes_size(); ++i) {
    COTRAIN_RETURN_IF_ERROR(check_stats(m.episodes(i), "episode", i));
  }
  for (int i = 0; i < m.pool_episodes_size(); ++i) {
    const auto& pe = m.pool_episodes(i);
    const bool agent =
        pe.learner() == cotrain::v1::AGENT_OBSERVER || pe.learner() == cotrain::v1::AGENT_TARGET;
    // The opponent's fixed members: pe.learner() is the other agent.
    const int members =
        agent ? s.fixed_members[pe.learner() == cotrain::v1::AGENT_OBSERVER ? 1 : 0] : 0;
    const bool snapshot = pe.fixed_member() == 0 && pe.snapshot_id() >= 0;
    const bool fixed =
        pe.fixed_member() >= 1 && pe.fixed_member() <= members && pe.snapshot_id() == -1;
    if (!agent || !(snapshot || fixed) || !pe.has_stats()) {
      std::ostringstream o;
      o << where << ": pool episode " << i << " has learner " << static_cast<int>(pe.learner())
        << ", snapshot_id " << pe.snapshot_id() << ", fixed_member " << pe.fixed_member()
        << " (learner must be an agent and stats present; either snapshot_id >= 0 and "
        << "fixed_member 0, or snapshot_id -1 and fixed_member in [1, " << members << "])";
      return InvalidArgument(o.str());
    }
    COTRAIN_RETURN_IF_ERROR(check_stats(pe.stats(), "pool episode", i));
  }
  return OkStatus();
}

grpc::Status ToGrpc(const Status& s) {
  switch (s.code()) {
    case StatusCode::kOk:
      return grpc::Status::OK;
    case StatusCode::kInvalidArgument:
      return {grpc::StatusCode::INVALID_ARGUMENT, s.message()};
    case StatusCode::kFailedPrecondition:
      return {grpc::StatusCode::FAILED_PRECONDITION, s.message()};
    case StatusCode::kNotFound:
      return {grpc::StatusCode::NOT_FOUND, s.message()};
    case StatusCode::kUnavailable:
      return {grpc::StatusCode::UNAVAILABLE, s.message()};
    case StatusCode::kDataLoss:
      return {grpc::StatusCode::DATA_LOSS, s.message()};
    case StatusCode::kInternal:
      return {grpc::StatusCode::INTERNAL, s.message()};
  }
  return {grpc::StatusCode::UNKNOWN, s.message()};
}

}  // namespace cotrain::server
