// Writes seed inputs for the message fuzzers: a valid fragment of the fuzzers' expected shape
// (E = 2, L = 4), with one truncated step, and a valid hello. Usage: make_seeds DIR
#include <cstdio>
#include <fstream>
#include <string>

#include "common/config/config.h"
#include "learner/server/validate.h"
#include "proto/wire/convert.h"

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  const std::string dir = argv[1];
  cotrain::Fragment f;
  f.policy_version = 5;
  for (int a = 0; a < cotrain::kNumAgents; ++a) {
    cotrain::AgentFragment& g = f.agents[a];
    g.agent = static_cast<cotrain::AgentId>(a);
    g.num_envs = 2;
    g.length = 4;
    g.obs_dim = cotrain::ObsDim(g.agent);
    const size_t n = 8;
    g.obs.assign(n * g.obs_dim, 0.25f);
    g.actions.assign(n, 0.1f);
    g.logp.assign(n, -0.9f);
    g.mean.assign(n, 0.0f);
    g.log_std.assign(n, -0.5f);
    g.rewards.assign(n, a == 0 ? 0.5f : -0.5f);
    g.terminated.assign(n, 0);
    g.truncated.assign(n, 0);
    g.truncated[5] = 1;
    g.truncated_obs.assign(g.obs_dim, 0.5f);
    g.last_obs.assign(2 * g.obs_dim, 0.1f);
  }
  cotrain::EpisodeStats s;
  s.observer_return = 3.0;
  s.length = 4;
  s.ospa = 400.0;
  f.episodes.push_back(s);
  cotrain::v1::RolloutFragment m;
  cotrain::wire::ToProto(f, "actor-seed", 1, &m);
  cotrain::Config config;
  config.train.fragment_length = 4;
  const auto shapes = cotrain::server::ShapesFor(config, 2);
  const cotrain::Status st = cotrain::server::ValidateFragment(m, &shapes, 5, 1 << 20);
  if (!st.ok()) {
    std::fprintf(stderr, "seed fragment is not valid: %s\n", st.ToString().c_str());
    return 1;
  }
  std::ofstream(dir + "/fragment/valid.bin", std::ios::binary) << m.SerializeAsString();
  // The same with the opponent-pool fields: per-step trainable masks (the target
  // played a snapshot in copy 1) and one pool episode.
  for (int a = 0; a < cotrain::kNumAgents; ++a) f.agents[a].trainable.assign(8, 1);
  for (int t = 0; t < 4; ++t) f.agents[1].trainable[t * 2 + 1] = 0;
  f.pool_episodes.push_back({cotrain::AgentId::kObserver, 2, s});
  cotrain::wire::ToProto(f, "actor-seed", 2, &m);
  const cotrain::Status ps = cotrain::server::ValidateFragment(m, &shapes, 5, 1 << 20);
  if (!ps.ok()) {
    std::fprintf(stderr, "seed pool fragment is not valid: %s\n", ps.ToString().c_str());
    return 1;
  }
  std::ofstream(dir + "/fragment/pool.bin", std::ios::binary) << m.SerializeAsString();
  cotrain::v1::HelloRequest h;
  h.set_protocol_version(cotrain::wire::kProtocolVersion);
  h.set_actor_name("actor-seed");
  h.set_num_envs(2);
  h.set_seed(7);
  const cotrain::Status hs = cotrain::server::ValidateHello(h, config, 64u << 20);
  if (!hs.ok()) {
    std::fprintf(stderr, "seed hello is not valid: %s\n", hs.ToString().c_str());
    return 1;
  }
  std::ofstream(dir + "/hello/valid.bin", std::ios::binary) << h.SerializeAsString();
  return 0;
}
