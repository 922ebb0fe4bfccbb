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

namespace {
constexpr char kLatestEvSuffix[] = "_explained_var_latest";
}  // namespace

void AddPoolColumns(const OpponentPool& pool, const Config& config, const TrainReport& report,
                    MetricsRow* row) {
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
  // Each critic's explained variance over its rows of latest-vs-latest episodes only: with pool
  // members in the batch, <agent>_explained_var also explains the difference between opponents.
  for (int a = 0; a < kNumAgents; ++a) {
    row->extra.emplace_back(std::string(AgentName(static_cast<AgentId>(a))) + kLatestEvSuffix,
                            on ? report.agents[a].explained_var_latest : nan);
  }
  // Per fixed member: the observer's mean return in this batch's episodes against it.
  for (const FixedMemberEpisodes& m : report.fixed_members) {
    const std::string written = FixedMemberSpecs(config, m.agent)[static_cast<size_t>(m.index)];
    std::string spec = written;
    for (char& ch : spec) {
      if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
    }
    const std::string column = std::string("vs_") + AgentName(m.agent) + "_" +
                               std::to_string(m.index) + "_" + spec + "_return";
    const double value =
        m.episodes > 0 ? m.observer_return_sum / static_cast<double>(m.episodes) : nan;
    row->extra.emplace_back(column, value);
    row->fixed_member_returns.push_back({column, AgentName(m.agent), m.index, written, value});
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

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() &&
         s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// The extra columns with a metric of their own in LearnerMetrics::Publish, and those exported
// otherwise: "ranks" by the learner's info metric, the service's figures (sampled_sps, refused,
// sessions, sessions_lost, queue) at scrape time by learner_run.cc.
bool HandledColumn(const std::string& c) {
  static const char* const kColumns[] = {"lr",
                                         "ranks",
                                         "allreduce_seconds",
                                         "wait_seconds",
                                         "sampled_sps",
                                         "lag_mean",
                                         "lag_max",
                                         "dropped_fragments",
                                         "dropped_steps",
                                         "refused",
                                         "sessions",
                                         "sessions_lost",
                                         "queue",
                                         "checkpoint_failures",
                                         "pool_episodes",
                                         "pool_snapshots"};
  for (const char* k : kColumns) {
    if (c == k) return true;
  }
  return false;
}

}  // namespace

LearnerMetrics::LearnerMetrics(prometheus::Registry* registry) : registry_(registry) {
  // The metrics every row sets, registered now so that a scrape before the first iteration
  // already lists them (counters at 0, histograms empty).
  Counter("cotrain_learner_iterations_total", "Training iterations (PPO updates of both agents).");
  Counter("cotrain_learner_env_steps_trained_total", "Env steps trained on.");
  Counter("cotrain_learner_episodes_total", "Latest-vs-latest episodes finished.");
  Histogram("cotrain_learner_update_seconds", "");
  Histogram("cotrain_learner_batch_wait_seconds", "");
}

prometheus::Gauge& LearnerMetrics::Gauge(const std::string& name, const std::string& help,
                                         const std::map<std::string, std::string>& labels) {
  return prometheus::BuildGauge().Name(name).Help(help).Register(*registry_).Add(labels);
}

prometheus::Counter& LearnerMetrics::Counter(const std::string& name, const std::string& help,
                                             const std::map<std::string, std::string>& labels) {
  return prometheus::BuildCounter().Name(name).Help(help).Register(*registry_).Add(labels);
}

prometheus::Histogram& LearnerMetrics::Histogram(const std::string& name, const std::string& help) {
  static const std::map<std::string, std::string> kHelp = {
      {"cotrain_learner_update_seconds",
       "Wall time of one update of both agents (CoTrainer::Train), seconds."},
      {"cotrain_learner_batch_wait_seconds",
       "Wall time spent assembling one training batch (waiting for fragments), seconds."},
      {"cotrain_learner_allreduce_seconds",
       "Wall time of one iteration inside the learner ranks' collectives, seconds."}};
  const auto it = kHelp.find(name);
  return prometheus::BuildHistogram()
      .Name(name)
      .Help(it != kHelp.end() ? it->second : help)
      .Register(*registry_)
      .Add({}, DurationBucketsSeconds());
}

namespace {

// The value of metrics.csv column `name` in row.extra; NaN when the row has no such column.
double Column(const MetricsRow& row, const char* name) {
  for (const auto& [k, v] : row.extra) {
    if (k == name) return v;
  }
  return std::nan("");
}

void Observe(prometheus::Histogram& h, double v) {
  if (!std::isnan(v)) h.Observe(v);
}

}  // namespace

void LearnerMetrics::Publish(const MetricsRow& row) {
  PublishRun(row);
  PublishAgents(row);
  PublishPool(row);
  PublishOtherColumns(row);
}

void LearnerMetrics::PublishRun(const MetricsRow& row) {
  const auto column = [&](const char* name) { return Column(row, name); };
  // Totals of the run (restored on resume).
  SetCounterTotal(Counter("cotrain_learner_iterations_total", ""),
                  static_cast<double>(row.iteration));
  SetCounterTotal(Counter("cotrain_learner_env_steps_trained_total", ""),
                  static_cast<double>(row.env_steps));
  SetCounterTotal(Counter("cotrain_learner_episodes_total", ""), static_cast<double>(row.episodes));
  SetCounterTotal(Counter("cotrain_learner_dropped_fragments_total",
                          "Fragments dropped for policy lag (older than service.max_policy_lag)."),
                  column("dropped_fragments"));
  SetCounterTotal(Counter("cotrain_learner_dropped_env_steps_total",
                          "Env steps of the fragments dropped for policy lag."),
                  column("dropped_steps"));
  SetCounterTotal(Counter("cotrain_learner_checkpoint_failures_total",
                          "Checkpoints that failed to save (in this process)."),
                  column("checkpoint_failures"));
  // Per iteration.
  Observe(Histogram("cotrain_learner_update_seconds", ""), row.train_seconds);
  Observe(Histogram("cotrain_learner_batch_wait_seconds", ""), column("wait_seconds"));
  if (column("ranks") > 1) {
    Observe(Histogram("cotrain_learner_allreduce_seconds", ""), column("allreduce_seconds"));
  }
  // The latest row.
  Gauge("cotrain_learner_env_steps_budget", "The run's step budget (train.total_steps).")
      .Set(static_cast<double>(row.total_steps));
  Gauge("cotrain_learner_policy_version", "Version of the weights sent to the actors.")
      .Set(static_cast<double>(row.version));
  Gauge("cotrain_learner_learning_rate", "Learning rate of the last update.").Set(column("lr"));
  Gauge("cotrain_learner_policy_lag_mean",
        "Mean policy versions the last batch's fragments were behind.")
      .Set(column("lag_mean"));
  Gauge("cotrain_learner_policy_lag_max",
        "Most policy versions a fragment of the last batch was behind.")
      .Set(column("lag_max"));
  Gauge("cotrain_learner_episode_length",
        "Mean length of the last 100 episodes, steps (NaN before the first).")
      .Set(row.episode_length);
  Gauge("cotrain_learner_ospa_meters",
        "Mean OSPA of the last 100 episodes, meters (NaN before the first).")
      .Set(row.ospa);
}

void LearnerMetrics::PublishAgents(const MetricsRow& row) {
  for (int a = 0; a < kNumAgents; ++a) {
    const AgentTrainStats& s = row.agents[a];
    const std::map<std::string, std::string> agent = {
        {"agent", AgentName(static_cast<AgentId>(a))}};
    Gauge("cotrain_learner_episode_return",
          "Mean return of the last 100 episodes (NaN before the first).", agent)
        .Set(a == 0 ? row.observer_return : row.target_return);
    Gauge("cotrain_learner_explained_variance",
          "Explained variance of the value targets by the critic before the last update.", agent)
        .Set(s.explained_var);
    Gauge("cotrain_learner_kl", "Mean KL(behaviour || updated policy) of the last update.", agent)
        .Set(s.kl);
    Gauge("cotrain_learner_kl_coeff", "KL penalty coefficient after the last update.", agent)
        .Set(s.kl_coeff);
    Gauge("cotrain_learner_entropy", "Mean policy entropy of the last update, nats.", agent)
        .Set(s.entropy);
    Gauge("cotrain_learner_policy_loss", "Policy loss of the last update.", agent)
        .Set(s.policy_loss);
    Gauge("cotrain_learner_vf_loss", "Value loss of the last update.", agent).Set(s.vf_loss);
    Gauge("cotrain_learner_grad_norm", "Gradient norm of the last update (before clipping).", agent)
        .Set(s.grad_norm);
    Gauge("cotrain_learner_policy_std", "Mean action standard deviation of the last update.", agent)
        .Set(s.policy_std);
  }
}

void LearnerMetrics::PublishPool(const MetricsRow& row) {
  const auto column = [&](const char* name) { return Column(row, name); };
  // The opponent pool: only with pool.enabled (its columns are NaN without).
  if (const double e = column("pool_episodes"); !std::isnan(e)) {
    SetCounterTotal(Counter("cotrain_learner_pool_episodes_total",
                            "Opponent-pool episodes scored (across resumes)."),
                    e);
    Gauge("cotrain_learner_pool_snapshots", "Snapshots in the opponent pool, both agents.")
        .Set(column("pool_snapshots"));
    for (int a = 0; a < kNumAgents; ++a) {
      const std::string name = AgentName(static_cast<AgentId>(a));
      const double rows = column((name + "_rows").c_str());
      if (!std::isnan(rows)) {
        Counter("cotrain_learner_agent_rows_trained_total",
                "Rows (own steps) each agent trained on: the batches' env steps less those an "
                "opponent-pool member played it in.",
                {{"agent", name}})
            .Increment(rows);
      }
      const double ev = column((name + kLatestEvSuffix).c_str());
      if (!std::isnan(ev)) {  // NaN: no latest-vs-latest row in the batch
        Gauge("cotrain_learner_explained_variance_latest",
              "Explained variance of the value targets by the critic before the last update, "
              "over the rows of latest-vs-latest episodes only (no pool member on the other side).",
              {{"agent", name}})
            .Set(ev);
      }
    }
  }
  for (const MetricsRow::FixedMemberReturn& m : row.fixed_member_returns) {
    Gauge("cotrain_learner_fixed_member_return",
          "The observer's mean return against a fixed pool member in the last batch (NaN: it "
          "played no episode).",
          {{"agent", m.agent}, {"member", std::to_string(m.index)}, {"spec", m.spec}})
        .Set(m.value);
  }
}

void LearnerMetrics::PublishOtherColumns(const MetricsRow& row) {
  // The rest: the evaluation's eval_<observer>_{return,ospa}, kept until the next evaluation,
  // and any other column as a gauge of its own.
  bool evaluated = false;
  for (const auto& [name, value] : row.extra) {
    if (HandledColumn(name) || EndsWith(name, "_rows") || EndsWith(name, kLatestEvSuffix)) {
      continue;
    }
    bool member = false;
    for (const auto& m : row.fixed_member_returns) member = member || m.column == name;
    if (member) continue;
    if (name.rfind("eval_", 0) == 0 && (EndsWith(name, "_return") || EndsWith(name, "_ospa"))) {
      if (std::isnan(value)) continue;
      evaluated = true;
      const bool ret = EndsWith(name, "_return");
      const std::string who = name.substr(5, name.size() - 5 - (ret ? 7 : 5));
      if (ret) {
        Gauge("cotrain_learner_eval_return",
              "The observer's mean return in the latest evaluation (eval.every), "
              "by observer policy: cotrained, p (P-controller), random.",
              {{"observer", who}})
            .Set(value);
      } else {
        Gauge("cotrain_learner_eval_ospa_meters",
              "Mean OSPA in the latest evaluation by observer policy, meters.", {{"observer", who}})
            .Set(value);
      }
      continue;
    }
    Gauge("cotrain_learner_" + MetricSuffix(name),
          "metrics.csv column " + name + " of the latest iteration (docs/training.md).")
        .Set(value);
  }
  if (evaluated) {
    Gauge("cotrain_learner_eval_iteration", "The iteration of the latest evaluation.")
        .Set(static_cast<double>(row.iteration));
    Counter("cotrain_learner_evaluations_total", "Evaluations run during training.").Increment();
  }
}

}  // namespace cotrain
