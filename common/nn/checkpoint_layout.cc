#include "common/nn/checkpoint_layout.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <vector>

namespace cotrain {

namespace fs = std::filesystem;

std::string CheckpointModelFile(AgentId agent) {
  return std::string(AgentName(agent)) + "_model.pt";
}
std::string CheckpointOptimFile(AgentId agent) {
  return std::string(AgentName(agent)) + "_optim.pt";
}

std::string CheckpointDirName(int64_t iteration) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%s%08lld", kCheckpointPrefix, static_cast<long long>(iteration));
  return buf;
}

namespace {

std::vector<std::string> CheckpointFiles() {
  std::vector<std::string> files = {kCheckpointState, kCheckpointConfig};
  for (int a = 0; a < kNumAgents; ++a) {
    files.push_back(CheckpointModelFile(static_cast<AgentId>(a)));
    files.push_back(CheckpointOptimFile(static_cast<AgentId>(a)));
  }
  return files;
}

// Files a checkpoint has only with some features (the opponent pool): listed in the
// marker, and so checked, when present at save time.
constexpr const char* kOptionalCheckpointFiles[] = {kCheckpointPoolState, kCheckpointPoolTensors};

// Limits of a model a checkpoint may describe (LoadCheckpointConfig).
constexpr size_t kMaxCheckpointLayers = 32;
constexpr double kMaxCheckpointParams = 64e6;

// FNV-1a, 64 bit, of a whole file: detects damaged bytes before LibTorch parses them (its
// TorchScript importer can crash on a damaged archive, docs/reliability.md). Not cryptographic.
Result<uint64_t> HashFile(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) return DataLoss("cannot read '" + p.string() + "'");
  uint64_t h = 14695981039346656037ull;
  char buf[1 << 16];
  while (in) {
    in.read(buf, sizeof buf);
    const std::streamsize n = in.gcount();
    for (std::streamsize i = 0; i < n; ++i) {
      h ^= static_cast<unsigned char>(buf[i]);
      h *= 1099511628211ull;
    }
  }
  if (in.bad()) return DataLoss("reading '" + p.string() + "' failed");
  return h;
}

std::string Hex(uint64_t v) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
  return buf;
}

// Upper bound of a marker we read: 6 short lines; anything longer is not ours.
constexpr std::uintmax_t kMaxMarkerBytes = 4096;

}  // namespace

Result<std::string> MakeCheckpointMarker(const std::string& dir, const std::string& name) {
  std::string text = name + "\n";
  for (const auto& f : CheckpointFiles()) {
    std::error_code ec;
    const std::uintmax_t size = fs::file_size(fs::path(dir) / f, ec);
    if (ec) return Internal("cannot stat '" + (fs::path(dir) / f).string() + "': " + ec.message());
    Result<uint64_t> hash = HashFile(fs::path(dir) / f);
    if (!hash.ok()) return Internal(hash.status().message());
    text += f + " " + std::to_string(size) + " " + Hex(*hash) + "\n";
  }
  for (const char* f : kOptionalCheckpointFiles) {
    const fs::path p = fs::path(dir) / f;
    std::error_code ec;
    if (!fs::exists(p, ec)) continue;
    const std::uintmax_t size = fs::file_size(p, ec);
    if (ec) return Internal("cannot stat '" + p.string() + "': " + ec.message());
    Result<uint64_t> hash = HashFile(p);
    if (!hash.ok()) return Internal(hash.status().message());
    text += std::string(f) + " " + std::to_string(size) + " " + Hex(*hash) + "\n";
  }
  return text;
}

Status CheckCheckpointComplete(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) return NotFound("checkpoint '" + dir + "' is not a directory");
  const fs::path marker = fs::path(dir) / kCheckpointMarker;
  if (!fs::exists(marker, ec)) {
    return DataLoss("checkpoint '" + dir + "' is partial: no " + kCheckpointMarker +
                    " marker (a save was interrupted)");
  }
  for (const auto& f : CheckpointFiles()) {
    if (!fs::exists(fs::path(dir) / f, ec)) {
      return DataLoss("checkpoint '" + dir + "' lacks " + f);
    }
  }
  const std::uintmax_t marker_size = fs::file_size(marker, ec);
  if (ec || marker_size > kMaxMarkerBytes) {
    return DataLoss("checkpoint '" + dir + "': unreadable or oversized " + kCheckpointMarker);
  }
  std::ifstream in(marker);
  std::string line;
  std::getline(in, line);  // the directory name
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    // "FILE SIZE" or "FILE SIZE HASH" (16 hex digits).
    std::vector<std::string> fields;
    for (size_t at = 0; at <= line.size();) {
      const size_t sp = std::min(line.find(' ', at), line.size());
      fields.push_back(line.substr(at, sp - at));
      at = sp + 1;
    }
    unsigned long long want = 0, want_hash = 0;
    bool ok = (fields.size() == 2 || fields.size() == 3) && !fields[0].empty();
    for (size_t i = 1; ok && i < fields.size(); ++i) {
      const std::string& f = fields[i];
      unsigned long long* out = i == 1 ? &want : &want_hash;
      const auto [end, err] =
          std::from_chars(f.data(), f.data() + f.size(), *out, i == 1 ? 10 : 16);
      ok = !f.empty() && err == std::errc() && end == f.data() + f.size();
    }
    if (!ok) {
      return DataLoss("checkpoint '" + dir + "': malformed " + kCheckpointMarker + " line '" +
                      line.substr(0, 80) + "'");
    }
    const std::string& file = fields[0];
    if (file.find('/') != std::string::npos || file == "." || file == "..") {
      return DataLoss("checkpoint '" + dir + "': " + kCheckpointMarker + " names '" +
                      file.substr(0, 80) + "', not a file of the checkpoint");
    }
    const std::uintmax_t have = fs::file_size(fs::path(dir) / file, ec);
    if (ec) return DataLoss("checkpoint '" + dir + "' lacks " + file + " named by its marker");
    if (have != want) {
      return DataLoss("checkpoint '" + dir + "': " + file + " has " + std::to_string(have) +
                      " bytes, the marker recorded " + std::to_string(want) +
                      " (truncated or overwritten)");
    }
    if (fields.size() == 3) {
      Result<uint64_t> hash = HashFile(fs::path(dir) / file);
      if (!hash.ok()) return DataLoss("checkpoint '" + dir + "': " + hash.status().message());
      if (*hash != want_hash) {
        return DataLoss("checkpoint '" + dir + "': " + file + " has checksum " + Hex(*hash) +
                        ", the marker recorded " + Hex(want_hash) + " (damaged file)");
      }
    }
  }
  return OkStatus();
}

CheckpointScan ScanCheckpoints(const std::string& run_dir) {
  CheckpointScan scan;
  const fs::path root = fs::path(run_dir) / "checkpoints";
  std::error_code ec;
  if (!fs::is_directory(root, ec)) return scan;
  std::vector<std::pair<long long, std::string>> found;
  for (const auto& entry : fs::directory_iterator(root, ec)) {
    const std::string name = entry.path().filename().string();
    std::error_code dir_ec;
    if (name.rfind(kCheckpointPrefix, 0) != 0 || !entry.is_directory(dir_ec)) continue;
    const std::string num = name.substr(std::string(kCheckpointPrefix).size());
    long long it = -1;
    const auto [end, err] = std::from_chars(num.data(), num.data() + num.size(), it);
    if (num.empty() || err != std::errc() || end != num.data() + num.size() || it < 0) {
      scan.skipped.push_back(entry.path().string() + ": not a checkpoint name");
      continue;
    }
    found.emplace_back(it, entry.path().string());
  }
  std::sort(found.begin(), found.end(),
            [](const auto& a, const auto& b) { return a.first > b.first; });
  for (const auto& [it, path] : found) {
    const Status st = CheckCheckpointComplete(path);
    if (st.ok()) {
      scan.complete.push_back(path);
    } else {
      scan.skipped.push_back(st.message());
    }
  }
  return scan;
}

Result<std::string> LatestCheckpointDir(const std::string& run_dir) {
  const fs::path root = fs::path(run_dir) / "checkpoints";
  std::error_code ec;
  if (!fs::is_directory(root, ec)) return NotFound("no checkpoints directory in '" + run_dir + "'");
  CheckpointScan scan = ScanCheckpoints(run_dir);
  if (scan.complete.empty()) return NotFound("no complete checkpoint in '" + root.string() + "'");
  return scan.complete.front();
}

Result<std::string> ResolveCheckpointDir(const std::string& dir) {
  Status st = CheckCheckpointComplete(dir);
  if (st.ok()) return dir;
  std::error_code ec;
  if (fs::is_directory(fs::path(dir) / "checkpoints", ec)) return LatestCheckpointDir(dir);
  return st;
}

Result<CheckpointState> ParseCheckpointState(const std::string& text) {
  try {
    const nlohmann::json j = nlohmann::json::parse(text);
    CheckpointState s;
    s.version = j.at("version").get<int64_t>();
    const auto& c = j.at("counters");
    bool negative = s.version < 0;
    VisitCounters(s.counters, [&](const char* key, int64_t& value) {
      value = c.at(key).get<int64_t>();
      negative = negative || value < 0;
    });
    if (j.contains("extra")) {
      const auto& e = j.at("extra");
      VisitRunCounters(s.extra, [&](const char* key, int64_t& value) {
        if (e.contains(key)) value = e.at(key).get<int64_t>();
        negative = negative || value < 0;
      });
    }
    if (negative)
      return DataLoss(std::string("a negative counter or version in ") + kCheckpointState);
    for (int a = 0; a < kNumAgents; ++a) {
      const char* n = AgentName(static_cast<AgentId>(a));
      s.kl_coeff[a] = j.at("kl_coeff").at(n).get<double>();
      if (!std::isfinite(s.kl_coeff[a]) || s.kl_coeff[a] < 0.0) {
        return DataLoss(std::string("kl_coeff of the ") + n + " is " +
                        std::to_string(s.kl_coeff[a]));
      }
      s.rng_hex[a] = j.at("rng").at(n).get<std::string>();
    }
    return s;
  } catch (const std::exception& e) {
    return DataLoss(std::string("unreadable ") + kCheckpointState + ": " +
                    std::string(e.what()).substr(0, 300));
  }
}

std::string FormatCheckpointState(const CheckpointState& s,
                                  const int64_t (&num_parameters)[kNumAgents]) {
  nlohmann::json j;
  j["version"] = s.version;
  j["counters"] = nlohmann::json::object();
  VisitCounters(s.counters, [&](const char* key, int64_t value) { j["counters"][key] = value; });
  for (int a = 0; a < kNumAgents; ++a) {
    const char* n = AgentName(static_cast<AgentId>(a));
    j["kl_coeff"][n] = s.kl_coeff[a];
    j["rng"][n] = s.rng_hex[a];
    j["num_parameters"][n] = num_parameters[a];
  }
  j["extra"] = nlohmann::json::object();
  VisitRunCounters(s.extra, [&](const char* key, int64_t value) { j["extra"][key] = value; });
  return j.dump(2);
}

namespace {

Status FsyncPath(const fs::path& p, bool directory) {
  const int fd = ::open(p.c_str(), directory ? (O_RDONLY | O_DIRECTORY) : O_RDONLY);
  if (fd < 0) return Internal("cannot open '" + p.string() + "' to fsync: " + std::strerror(errno));
  const int rc = ::fsync(fd);
  ::close(fd);
  if (rc != 0) return Internal("fsync '" + p.string() + "' failed: " + std::strerror(errno));
  return OkStatus();
}

// Tests only (SetCommitHooksForTesting).
CommitTestingHooks g_commit_hooks;

void AtCommitStep(const char* step) {
  if (g_commit_hooks.at_step != nullptr) g_commit_hooks.at_step(step);
}

constexpr char kTempPrefix[] = ".tmp-";
constexpr char kAsidePrefix[] = ".old-";

// The pid of a "<prefix><name>-<pid>" directory, or -1.
long long TempOwner(const std::string& filename, const char* prefix = kTempPrefix) {
  if (filename.rfind(prefix, 0) != 0) return -1;
  const size_t dash = filename.rfind('-');
  long long pid = -1;
  const char* first = filename.data() + dash + 1;
  const char* last = filename.data() + filename.size();
  const auto [end, err] = std::from_chars(first, last, pid);
  return err == std::errc() && end == last && pid > 0 ? pid : -1;
}

}  // namespace

void SetCommitHooksForTesting(const CommitTestingHooks& hooks) { g_commit_hooks = hooks; }

int RemoveStaleCheckpointTemporaries(const std::string& run_dir, int* restored) {
  const fs::path root = fs::path(run_dir) / "checkpoints";
  const long long self = static_cast<long long>(::getpid());
  std::error_code ec;
  int removed = 0;
  if (restored != nullptr) *restored = 0;
  if (!fs::is_directory(root, ec)) return 0;
  const auto dead = [self](long long pid) {
    return pid == self || (::kill(static_cast<pid_t>(pid), 0) != 0 && errno == ESRCH);
  };
  std::vector<fs::path> temporaries, asides;
  for (const auto& entry : fs::directory_iterator(root, ec)) {
    const std::string name = entry.path().filename().string();
    if (const long long pid = TempOwner(name); pid > 0 && dead(pid)) {
      temporaries.push_back(entry.path());
    } else if (const long long owner = TempOwner(name, kAsidePrefix); owner > 0 && dead(owner)) {
      asides.push_back(entry.path());
    }
  }
  // A checkpoint moved aside by a Commit that died before the new one took its name (a
  // filesystem without RENAME_EXCHANGE) is the only complete copy of its iteration: it goes back.
  for (const fs::path& aside : asides) {
    const std::string name = aside.filename().string();
    const fs::path original =
        root / name.substr(std::strlen(kAsidePrefix), name.rfind('-') - std::strlen(kAsidePrefix));
    std::error_code rm_ec;
    if (!fs::exists(original, rm_ec)) {
      fs::rename(aside, original, rm_ec);
      if (!rm_ec && restored != nullptr) ++*restored;
    } else if (fs::remove_all(aside, rm_ec) > 0 && !rm_ec) {
      ++removed;
    }
  }
  for (const fs::path& tmp : temporaries) {
    std::error_code rm_ec;
    if (fs::remove_all(tmp, rm_ec) > 0 && !rm_ec) ++removed;
  }
  return removed;
}

std::vector<std::string> PruneCheckpoints(const std::string& run_dir, int keep, int keep_every) {
  std::vector<std::string> deleted;
  const CheckpointScan scan = ScanCheckpoints(run_dir);  // complete ones, newest first
  for (size_t i = static_cast<size_t>(std::max(keep, 1)); i < scan.complete.size(); ++i) {
    const std::string name = fs::path(scan.complete[i]).filename().string();
    long long it = -1;
    const std::string num = name.substr(std::string(kCheckpointPrefix).size());
    std::from_chars(num.data(), num.data() + num.size(), it);
    if (keep_every > 0 && it >= 0 && it % keep_every == 0) continue;
    std::error_code ec;
    fs::remove_all(scan.complete[i], ec);
    if (!ec) deleted.push_back(scan.complete[i]);
  }
  return deleted;
}

Result<CheckpointWriter> CheckpointWriter::Begin(const std::string& run_dir, int64_t iteration) {
  CheckpointWriter w;
  const fs::path root = fs::path(run_dir) / "checkpoints";
  w.root_ = root.string();
  w.name_ = CheckpointDirName(iteration);
  w.tmp_ = (root / (kTempPrefix + w.name_ + "-" + std::to_string(::getpid()))).string();
  std::error_code ec;
  fs::create_directories(root, ec);
  if (ec) return Internal("cannot create '" + root.string() + "': " + ec.message());
  RemoveStaleCheckpointTemporaries(run_dir);
  fs::create_directories(w.tmp_, ec);
  if (ec) return Internal("cannot create '" + w.tmp_ + "': " + ec.message());
  w.owns_tmp_ = true;
  return w;
}

CheckpointWriter::CheckpointWriter(CheckpointWriter&& other) noexcept
    : root_(std::move(other.root_)),
      name_(std::move(other.name_)),
      tmp_(std::move(other.tmp_)),
      owns_tmp_(other.owns_tmp_) {
  other.owns_tmp_ = false;
}

CheckpointWriter::~CheckpointWriter() {
  if (!owns_tmp_) return;
  std::error_code ec;
  fs::remove_all(tmp_, ec);
}

Status CheckpointWriter::WriteText(const std::string& file, const std::string& text) const {
  return WriteFileBytes((fs::path(tmp_) / file).string(), text);
}

Status CheckpointWriter::Commit() {
  const fs::path tmp(tmp_), final_dir = fs::path(root_) / name_;
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(tmp, ec)) {
    COTRAIN_RETURN_IF_ERROR(FsyncPath(entry.path(), false));
  }
  if (ec) return Internal("cannot list '" + tmp_ + "': " + ec.message());
  // The marker goes last: a directory without it is never loaded.
  Result<std::string> marker = MakeCheckpointMarker(tmp_, name_);
  if (!marker.ok()) return marker.status();
  COTRAIN_RETURN_IF_ERROR(WriteText(kCheckpointMarker, *marker));
  COTRAIN_RETURN_IF_ERROR(FsyncPath(tmp / kCheckpointMarker, false));
  COTRAIN_RETURN_IF_ERROR(FsyncPath(tmp, true));
  if (fs::exists(final_dir, ec)) {
    // A checkpoint of this iteration is there (a run resumed from an older one): it is replaced
    // without a moment in which neither is complete. The two directories swap atomically; the
    // old one is then deleted under the temporary name (a crash before that leaves it there as a
    // dead save's temporary, removed at the next start).
    if (!g_commit_hooks.no_exchange &&
        ::renameat2(AT_FDCWD, tmp_.c_str(), AT_FDCWD, final_dir.c_str(), RENAME_EXCHANGE) == 0) {
      AtCommitStep("swapped");
      COTRAIN_RETURN_IF_ERROR(FsyncPath(root_, true));
      fs::remove_all(tmp, ec);
      return OkStatus();
    }
    if (!g_commit_hooks.no_exchange && errno != EINVAL && errno != ENOSYS && errno != ENOTSUP) {
      return Internal("cannot swap '" + tmp_ + "' with '" + final_dir.string() +
                      "': " + std::strerror(errno));
    }
    // A filesystem without RENAME_EXCHANGE: the old one goes aside (a name the scan does not
    // take), the new one in, and only then the old one is deleted. A crash in between leaves the
    // old one aside: the next start's RemoveStaleCheckpointTemporaries puts it back.
    const fs::path aside =
        fs::path(root_) / (kAsidePrefix + name_ + "-" + std::to_string(::getpid()));
    fs::remove_all(aside, ec);
    fs::rename(final_dir, aside, ec);
    if (ec) {
      return Internal("cannot move '" + final_dir.string() + "' aside: " + ec.message());
    }
    AtCommitStep("moved aside");
    fs::rename(tmp, final_dir, ec);
    if (ec) {
      const std::string why = ec.message();
      fs::rename(aside, final_dir, ec);  // the old one back
      return Internal("cannot rename '" + tmp_ + "' to '" + final_dir.string() + "': " + why);
    }
    AtCommitStep("renamed");
    COTRAIN_RETURN_IF_ERROR(FsyncPath(root_, true));
    fs::remove_all(aside, ec);
    return OkStatus();
  }
  fs::rename(tmp, final_dir, ec);
  if (ec) {
    return Internal("cannot rename '" + tmp_ + "' to '" + final_dir.string() +
                    "': " + ec.message());
  }
  return FsyncPath(root_, true);
}

Result<Config> LoadCheckpointConfig(const std::string& dir) {
  Result<Config> cfg = LoadConfigFromFile((fs::path(dir) / kCheckpointConfig).string());
  if (!cfg.ok()) return cfg;
  // The config's bounds limit each layer's width, not the number of layers: a damaged config.yaml
  // could ask the loader to allocate a model of many GiB before any file is checked. Refuse models
  // far beyond anything this project trains.
  for (const std::vector<int>* layers :
       {&cfg->model.hidden, &cfg->model.vf_hidden, &cfg->model.observer.hidden,
        &cfg->model.observer.vf_hidden, &cfg->model.target.hidden, &cfg->model.target.vf_hidden}) {
    double params = 0.0;
    int width = 64;  // about the widest observation
    for (const int h : *layers) {
      params += static_cast<double>(width + 1) * h;
      width = h;
    }
    if (layers->size() > kMaxCheckpointLayers || params > kMaxCheckpointParams) {
      return DataLoss("checkpoint '" + dir + "': " + kCheckpointConfig + " describes a model of " +
                      std::to_string(layers->size()) + " hidden layers and ~" +
                      std::to_string(static_cast<long long>(params)) +
                      " parameters, beyond the loader's limit of " +
                      std::to_string(kMaxCheckpointLayers) + " layers and " +
                      std::to_string(static_cast<long long>(kMaxCheckpointParams)) +
                      " parameters (damaged file?)");
    }
  }
  return cfg;
}

}  // namespace cotrain
