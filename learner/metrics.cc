#include "learner/metrics.h"

#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <string_view>

#include "common/nn/frozen_policy.h"

namespace cotrain {

void EpisodeWindow::Add(const EpisodeStats& s) {
  window_.push_back(s);
  while (window_.size() > capacity_) window_.pop_front();
}

void EpisodeWindow::Fill(MetricsRow* row) const {
  if (window_.empty()) {
    const double nan = std::numeric_limits<double>::quiet_NaN();
    row->observer_return = row->target_return = row->episode_length = row->ospa = nan;
    return;
  }
  double r = 0, l = 0, o = 0;
  for (const auto& s : window_) {
    r += s.observer_return;
    l += s.length;
    o += s.ospa;
  }
  const double n = static_cast<double>(window_.size());
  row->observer_return = r / n;
  row->target_return = -r / n;
  row->episode_length = l / n;
  row->ospa = o / n;
}

MetricsWriter::~MetricsWriter() {
  if (file_) std::fclose(file_);
}

Status MetricsWriter::Open(const std::string& run_dir) {
  std::error_code ec;
  std::filesystem::create_directories(run_dir, ec);
  if (ec) return Internal("cannot create run dir '" + run_dir + "': " + ec.message());
  path_ = (std::filesystem::path(run_dir) / "metrics.csv").string();
  need_header_ = !std::filesystem::exists(path_, ec) || std::filesystem::file_size(path_, ec) == 0;
  header_checked_ = need_header_;
  failed_ = OkStatus();
  if (file_) std::fclose(file_);
  file_ = std::fopen(path_.c_str(), "a");
  if (!file_) return Internal("cannot open '" + path_ + "' for appending");
  return OkStatus();
}

void AddPoolColumns(const CoTrainer& trainer, const TrainReport& report, MetricsRow* row) {
  const OpponentPool& pool = trainer.pool();
  const bool on = pool.config().enabled;
  const double nan = std::nan("");
  row->extra.emplace_back("pool_episodes",
                          on ? static_cast<double>(pool.recorded_episodes()) : nan);
  row->extra.emplace_back("pool_snapshots",
                          on ? static_cast<double>(pool.snapshots(AgentId::kObserver).size() +
                                                   pool.snapshots(AgentId::kTarget).size())
                             : nan);
  // Each agent's rows in this batch: with fixed members or snapshots playing one agent, the
  // other trains on fewer samples than the batch holds (docs/training.md, "Most of the target's
  // episodes against the P-controller").
  for (int a = 0; a < kNumAgents; ++a) {
    row->extra.emplace_back(std::string(AgentName(static_cast<AgentId>(a))) + "_rows",
                            on ? static_cast<double>(report.agents[a].rows) : nan);
  }
  // Per fixed member: the observer's mean return in this batch's episodes against it.
  for (const FixedMemberEpisodes& m : report.fixed_members) {
    std::string spec = FixedMemberSpecs(trainer.config(), m.agent)[static_cast<size_t>(m.index)];
    for (char& ch : spec) {
      if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
    }
    row->extra.emplace_back(
        std::string("vs_") + AgentName(m.agent) + "_" + std::to_string(m.index) + "_" + spec +
            "_return",
        m.episodes > 0 ? m.observer_return_sum / static_cast<double>(m.episodes) : nan);
  }
}

std::string MetricsWriter::Header(const MetricsRow& row) {
  std::string h =
      "iteration,env_steps,elapsed_s,steps_per_s,version,episodes,observer_return,target_return,"
      "episode_length,ospa,train_seconds";
  for (int a = 0; a < kNumAgents; ++a) {
    const std::string p = std::string(AgentName(static_cast<AgentId>(a))) + "_";
    for (const char* k : {"policy_loss", "vf_loss", "kl", "kl_coeff", "entropy", "explained_var",
                          "grad_norm", "policy_std", "std_capped", "value_mean", "value_std"}) {
      h += "," + p + k;
    }
    const AgentTrainStats& st = row.agents[a];
    for (size_t i = 0; i < st.pi_saturation.size(); ++i)
      h += "," + p + "pi_sat" + std::to_string(i);
    for (size_t i = 0; i < st.vf_saturation.size(); ++i)
      h += "," + p + "vf_sat" + std::to_string(i);
  }
  for (const auto& [k, v] : row.extra) h += "," + k;
  return h;
}

std::string MetricsWriter::Csv(const MetricsRow& row,
                               const std::array<std::pair<size_t, size_t>, kNumAgents>* layers) {
  char buf[256];
  std::snprintf(buf, sizeof buf, "%lld,%lld,%.3f,%.1f,%lld,%lld,%.6g,%.6g,%.6g,%.6g,%.4f",
                static_cast<long long>(row.iteration), static_cast<long long>(row.env_steps),
                row.elapsed_s, row.steps_per_s, static_cast<long long>(row.version),
                static_cast<long long>(row.episodes), row.observer_return, row.target_return,
                row.episode_length, row.ospa, row.train_seconds);
  std::string s = buf;
  for (int i = 0; i < kNumAgents; ++i) {
    const AgentTrainStats& a = row.agents[i];
    std::snprintf(buf, sizeof buf, ",%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g,%.6g",
                  a.policy_loss, a.vf_loss, a.kl, a.kl_coeff, a.entropy, a.explained_var,
                  a.grad_norm, a.policy_std, a.std_capped, a.value_mean, a.value_std);
    s += buf;
    const auto columns = [&](const std::vector<double>& v, size_t count) {
      for (size_t k = 0; k < count; ++k) {
        std::snprintf(buf, sizeof buf, ",%.6g", k < v.size() ? v[k] : std::nan(""));
        s += buf;
      }
    };
    columns(a.pi_saturation, layers ? (*layers)[i].first : a.pi_saturation.size());
    columns(a.vf_saturation, layers ? (*layers)[i].second : a.vf_saturation.size());
  }
  for (const auto& [k, v] : row.extra) {
    std::snprintf(buf, sizeof buf, ",%.6g", v);
    s += buf;
  }
  return s;
}

namespace {

// The number of columns of `header` named `prefix` followed by a digit (prefix0, prefix1, ...).
size_t CountNumbered(const std::string& header, const std::string& prefix) {
  size_t n = 0, begin = 0;
  while (begin <= header.size()) {
    size_t end = header.find(',', begin);
    if (end == std::string::npos) end = header.size();
    const std::string_view col(header.data() + begin, end - begin);
    n += col.size() > prefix.size() && col.starts_with(prefix) &&
         std::isdigit(static_cast<unsigned char>(col[prefix.size()]));
    begin = end + 1;
  }
  return n;
}

}  // namespace

Status MetricsWriter::AdoptOrMoveAside(const MetricsRow& row) {
  std::string have;
  {
    std::ifstream in(path_);
    std::getline(in, have);
  }
  // An agent without measurements in this row (no samples) has no saturation columns of its
  // own: it takes the file's count, as Csv() does for every later row.
  MetricsRow probe = row;
  for (int a = 0; a < kNumAgents; ++a) {
    const std::string p = std::string(AgentName(static_cast<AgentId>(a))) + "_";
    AgentTrainStats& st = probe.agents[a];
    if (st.pi_saturation.empty()) st.pi_saturation.assign(CountNumbered(have, p + "pi_sat"), 0.0);
    if (st.vf_saturation.empty()) st.vf_saturation.assign(CountNumbered(have, p + "vf_sat"), 0.0);
  }
  if (have == Header(probe)) {
    for (int a = 0; a < kNumAgents; ++a) {
      layers_[a] = {probe.agents[a].pi_saturation.size(), probe.agents[a].vf_saturation.size()};
    }
    layers_known_ = true;
    return OkStatus();
  }
  const std::filesystem::path dir = std::filesystem::path(path_).parent_path();
  std::filesystem::path aside;
  std::error_code ec;
  for (int k = 1;; ++k) {
    aside = dir / ("metrics.old-columns-" + std::to_string(k) + ".csv");
    if (!std::filesystem::exists(aside, ec)) break;
  }
  std::filesystem::rename(path_, aside, ec);
  if (ec) {  // rows under the wrong header would be worse than none
    failed_ = Internal("'" + path_ + "' has other columns than this build's and moving it to '" +
                       aside.string() + "' failed: " + ec.message() + "; no rows are written");
    return failed_;
  }
  std::fclose(file_);
  file_ = std::fopen(path_.c_str(), "a");
  if (!file_) return Internal("cannot open '" + path_ + "' for appending");
  need_header_ = true;
  notice_ = "'" + path_ + "' had other columns (begun by another build?): its rows are now in '" +
            aside.string() + "', and a new metrics.csv begins here";
  return OkStatus();
}

Status MetricsWriter::Append(const MetricsRow& row) {
  if (!failed_.ok()) return failed_;
  if (!file_) return FailedPrecondition("MetricsWriter::Append before Open");
  if (!need_header_ && !header_checked_) {
    header_checked_ = true;
    COTRAIN_RETURN_IF_ERROR(AdoptOrMoveAside(row));
  }
  if (need_header_) {
    std::fprintf(file_, "%s\n", Header(row).c_str());
    need_header_ = false;
  }
  if (!layers_known_) {
    // A new file: its columns are this first row's (a resumed file's were adopted above).
    for (int a = 0; a < kNumAgents; ++a) {
      layers_[a] = {row.agents[a].pi_saturation.size(), row.agents[a].vf_saturation.size()};
    }
    layers_known_ = true;
  }
  std::fprintf(file_, "%s\n", Csv(row, &layers_).c_str());
  if (std::fflush(file_) != 0) return Internal("writing '" + path_ + "' failed");
  return OkStatus();
}

std::string MetricsWriter::FormatProgress(const MetricsRow& r) {
  char buf[512];
  std::string s;
  std::snprintf(buf, sizeof buf, "it %lld | %lld", static_cast<long long>(r.iteration),
                static_cast<long long>(r.env_steps));
  s += buf;
  if (r.total_steps > 0) {
    std::snprintf(buf, sizeof buf, "/%lld steps (%.1f%%)", static_cast<long long>(r.total_steps),
                  100.0 * static_cast<double>(r.env_steps) / static_cast<double>(r.total_steps));
    s += buf;
  } else {
    s += " steps";
  }
  std::snprintf(buf, sizeof buf, " | %.0f steps/s", r.steps_per_s);
  s += buf;
  if (r.total_steps > 0 && r.steps_per_s > 0) {
    const double eta =
        std::max<double>(0.0, static_cast<double>(r.total_steps - r.env_steps)) / r.steps_per_s;
    std::snprintf(buf, sizeof buf, " | ETA %.0fs", eta);
    s += buf;
  }
  std::snprintf(buf, sizeof buf, " | %.1fs | R_obs %.1f R_tgt %.1f len %.0f ospa %.0f (%lld ep)",
                r.elapsed_s, r.observer_return, r.target_return, r.episode_length, r.ospa,
                static_cast<long long>(r.episodes));
  s += buf;
  const char* names[kNumAgents] = {"obs", "tgt"};
  for (int a = 0; a < kNumAgents; ++a) {
    const AgentTrainStats& t = r.agents[a];
    std::snprintf(buf, sizeof buf, " | %s: pi %.3f vf %.3g kl %.4f/%.3g H %.2f ev %.2f std %.2f",
                  names[a], t.policy_loss, t.vf_loss, t.kl, t.kl_coeff, t.entropy, t.explained_var,
                  t.policy_std);
    s += buf;
    const auto most = [](const std::vector<double>& v) {
      double m = std::nan("");
      for (double x : v) m = std::isnan(m) ? x : std::max(m, x);
      return m;
    };
    if (!t.pi_saturation.empty()) {
      std::snprintf(buf, sizeof buf, " sat %.2f/%.2f", most(t.pi_saturation),
                    most(t.vf_saturation));
      s += buf;
    }
  }
  for (const auto& [k, v] : r.extra) {
    if (std::isnan(v)) continue;  // e.g. evaluation columns on iterations without evaluation
    std::snprintf(buf, sizeof buf, " | %s %.4g", k.c_str(), v);
    s += buf;
  }
  return s;
}

}  // namespace cotrain

namespace cotrain {
namespace {

// A column name as a Prometheus metric-name suffix: anything outside [a-zA-Z0-9_] becomes '_'.
std::string MetricSuffix(const std::string& column) {
  std::string s = column;
  for (char& c : s) {
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_') c = '_';
  }
  return s;
}

}  // namespace

void PublishRow(const MetricsRow& row, MetricsRegistry* registry) {
  MetricsRegistry& m = *registry;
  m.SetCounter("cotrain_learner_iterations_total", "training iterations (PPO updates) so far",
               static_cast<double>(row.iteration));
  m.SetCounter("cotrain_learner_env_steps_trained_total", "env steps trained on so far",
               static_cast<double>(row.env_steps));
  m.SetCounter("cotrain_learner_episodes_total", "latest-vs-latest episodes finished so far",
               static_cast<double>(row.episodes));
  m.SetGauge("cotrain_learner_env_steps_budget", "the run's step budget (train.total_steps)",
             static_cast<double>(row.total_steps));
  m.SetGauge("cotrain_learner_trained_steps_per_second",
             "env steps trained per second since this process started", row.steps_per_s);
  m.SetGauge("cotrain_learner_update_seconds", "wall time of the last update of both agents, s",
             row.train_seconds);
  m.SetGauge("cotrain_learner_policy_version", "version of the weights sent to the actors",
             static_cast<double>(row.version));
  m.SetGauge("cotrain_learner_episode_length", "mean length of the recent episodes, steps",
             row.episode_length);
  m.SetGauge("cotrain_learner_ospa_meters", "mean OSPA of the recent episodes, m", row.ospa);
  for (int a = 0; a < kNumAgents; ++a) {
    const AgentTrainStats& s = row.agents[a];
    const MetricsRegistry::Labels agent = {{"agent", AgentName(static_cast<AgentId>(a))}};
    m.SetGauge("cotrain_learner_episode_return", "mean return of the recent episodes",
               a == 0 ? row.observer_return : row.target_return, agent);
    m.SetGauge("cotrain_learner_explained_variance",
               "explained variance of the value targets by the critic before the update",
               s.explained_var, agent);
    m.SetGauge("cotrain_learner_kl", "mean KL(behaviour || updated policy) of the last update",
               s.kl, agent);
    m.SetGauge("cotrain_learner_entropy", "mean policy entropy, nats", s.entropy, agent);
    m.SetGauge("cotrain_learner_policy_loss", "policy loss of the last update", s.policy_loss,
               agent);
    m.SetGauge("cotrain_learner_vf_loss", "value loss of the last update", s.vf_loss, agent);
    m.SetGauge("cotrain_learner_policy_std", "mean action standard deviation", s.policy_std, agent);
  }
  for (const auto& [column, value] : row.extra) {
    if (std::isnan(value)) continue;
    m.SetGauge("cotrain_learner_" + MetricSuffix(column),
               "metrics.csv column " + column + " (docs/training.md)", value);
  }
}

}  // namespace cotrain
