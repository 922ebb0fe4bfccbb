#include "tools/trace.h"

#include <cstdio>
#include <nlohmann/json.hpp>
#include <sstream>

#include "common/env/geometry.h"
#include "common/env/tracking_env.h"

namespace cotrain {

const std::string& TraceHeader() {
  static const std::string kHeader =
      "episode,t,obs_x,obs_y,obs_phi,obs_omega,tgt_x,tgt_y,tgt_phi,tgt_omega,measured,z_range,"
      "z_bearing,est_px,est_py,est_vx,est_vy,p00,p01,p02,p03,p11,p12,p13,p22,p23,p33,entropy,"
      "kappa,o_obs0,o_obs1,o_obs2,o_obs3,o_obs4,o_obs5,o_tgt0,o_tgt1,o_tgt2,o_tgt3,r_obs,r_tgt,"
      "terminated,truncated,a_obs,a_tgt";
  return kHeader;
}

namespace {

class RowWriter {
 public:
  explicit RowWriter(std::ostream& out) : out_(out) {}
  void Num(double v) {
    char buf[40];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    Sep();
    out_ << buf;
  }
  void Int(long long v) {
    Sep();
    out_ << v;
  }
  void Empty() { Sep(); }
  void End() {
    out_ << '\n';
    first_ = true;
  }

 private:
  void Sep() {
    if (!first_) out_ << ',';
    first_ = false;
  }
  std::ostream& out_;
  bool first_ = true;
};

// Writes everything of row t up to and including the flags; actions follow.
void WriteState(RowWriter& w, int episode, const TrackingEnv& env, double r_obs, bool terminated,
                bool truncated) {
  w.Int(episode);
  w.Int(env.t());
  const Platform& o = env.observer();
  const Platform& g = env.target();
  w.Num(o.x), w.Num(o.y), w.Num(o.phi), w.Num(o.omega);
  w.Num(g.x), w.Num(g.y), w.Num(g.phi), w.Num(g.omega);
  w.Int(env.measured() ? 1 : 0);
  if (env.measured()) {
    w.Num(env.measurement()(0));
    w.Num(env.measurement()(1));
  } else {
    w.Empty();
    w.Empty();
  }
  const Track& tr = env.track();
  for (int i = 0; i < 4; ++i) w.Num(tr.x(i));
  for (int i = 0; i < 4; ++i) {
    for (int j = i; j < 4; ++j) w.Num(tr.P(i, j));
  }
  w.Num(env.entropy());
  w.Num(env.kappa());
  double oo[kObserverObsDim], ot[kTargetObsDim];
  env.WriteObservations(oo, ot);
  for (double v : oo) w.Num(v);
  for (double v : ot) w.Num(v);
  w.Num(r_obs);
  w.Num(-r_obs);
  w.Int(terminated ? 1 : 0);
  w.Int(truncated ? 1 : 0);
}

}  // namespace

std::vector<EpisodeStats> WriteRolloutTrace(Policy& observer, Policy& target, const EnvConfig& cfg,
                                            int episodes, uint64_t seed, std::ostream& out) {
  out << TraceHeader() << '\n';
  RowWriter w(out);
  std::vector<EpisodeStats> stats;
  TrackingEnv env(cfg);
  float oo[kObserverObsDim], ot[kTargetObsDim];
  for (int ep = 0; ep < episodes; ++ep) {
    const uint64_t s = seed + static_cast<uint64_t>(ep);
    env.Seed(s);
    Rng rng_o(PolicyStreamSeed(s, AgentId::kObserver));
    Rng rng_t(PolicyStreamSeed(s, AgentId::kTarget));
    env.Reset(oo, ot);
    // Row 0's reward is the reward function of the reset state; it is not part of the return.
    double r_obs = env.ObserverReward();
    bool terminated = false, truncated = false;
    while (true) {
      WriteState(w, ep, env, r_obs, terminated, truncated);
      if (env.done()) {
        w.Empty();
        w.Empty();
        w.End();
        break;
      }
      const double bo = env.true_bearing_to_target();
      const double bt = env.true_bearing_to_observer();
      float a_o = 0.0f, a_t = 0.0f;
      observer.Act({1, oo, &bo, &rng_o}, &a_o);
      target.Act({1, ot, &bt, &rng_t}, &a_t);
      const double ca_o = ClipAction(a_o), ca_t = ClipAction(a_t);
      w.Num(ca_o);
      w.Num(ca_t);
      w.End();
      const StepResult r = env.Step(a_o, a_t, oo, ot);
      r_obs = r.reward_observer;
      terminated = r.terminated;
      truncated = r.truncated;
    }
    stats.push_back(env.episode_stats());
  }
  return stats;
}

std::string CrossPlayJson(const std::vector<CrossPlayCell>& cells) {
  nlohmann::ordered_json j;
  j["cells"] = nlohmann::ordered_json::array();
  for (const CrossPlayCell& c : cells) {
    nlohmann::ordered_json e;
    e["observer"] = c.observer;
    e["target"] = c.target;
    e["episodes"] = c.result.episodes;
    e["return_mean"] = c.result.observer_return.mean;
    e["return_2sigma"] = c.result.observer_return.two_sigma;
    e["ospa_mean"] = c.result.ospa.mean;
    e["ospa_2sigma"] = c.result.ospa.two_sigma;
    e["length_mean"] = c.result.length_mean;
    j["cells"].push_back(e);
  }
  return j.dump(2) + "\n";
}

std::string CrossPlayMarkdown(const std::vector<CrossPlayCell>& cells,
                              const std::vector<std::string>& observers,
                              const std::vector<std::string>& targets) {
  std::ostringstream os;
  os << "Observer return (mean ± 2σ over episodes) / OSPA in m (mean ± 2σ); rows: targets, "
        "columns: observers\n\n";
  os << "| target \\ observer |";
  for (const auto& o : observers) os << " " << o << " |";
  os << "\n|---|";
  for (size_t i = 0; i < observers.size(); ++i) os << "---|";
  os << "\n";
  char buf[128];
  for (const auto& t : targets) {
    os << "| " << t << " |";
    for (const auto& o : observers) {
      for (const CrossPlayCell& c : cells) {
        if (c.observer == o && c.target == t) {
          std::snprintf(buf, sizeof buf, " %.2f ± %.2f / %.1f ± %.1f |",
                        c.result.observer_return.mean, c.result.observer_return.two_sigma,
                        c.result.ospa.mean, c.result.ospa.two_sigma);
          os << buf;
        }
      }
    }
    os << "\n";
  }
  return os.str();
}

}  // namespace cotrain
