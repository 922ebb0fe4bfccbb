// Fuzz target: what the checkpoint loader parses itself before LibTorch sees a byte: the COMPLETE
// marker with its file sizes (CheckCheckpointComplete), the newest-first scan of a run dir
// (ScanCheckpoints), state.json (ParseCheckpointState) and config.yaml (LoadCheckpointConfig, with
// its model-size limit). CoTrainer::LoadCheckpoint and the `ckpt:DIR` loader run these first.
//
// Not here: torch::load of the four .pt files. Debian's LibTorch headers do not compile with
// clang 14 in C++20 mode (incomplete c10::IValue in std::vector), so a libFuzzer build cannot link
// it; the torch side is covered by CheckpointMarker.MutatedTorchFilesAreDataLoss (GCC build,
// tests/learner/checkpoint_marker_test.cc) and the limitation is in docs/reliability.md.
//
// Input: a list of file overrides of a valid checkpoint directory, each
//   [1 byte file index][4 bytes little-endian length][length bytes]
// with the index taken modulo the 7 files: 0 state.json, 1 config.yaml, 2 COMPLETE, 3-6 the .pt
// files (only their sizes matter here). Files not overridden keep the valid template; its marker
// is the name-only form, so a changed file reaches the parsers; an override of the marker fuzzes
// the size check. A trailing incomplete record is cut to the bytes present.
//
// Every input must give errors that name their problem or values within the documented bounds;
// never a crash, hang or sanitizer report.
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>

#include "common/config/config.h"
#include "common/nn/checkpoint_layout.h"

namespace {

namespace fs = std::filesystem;

constexpr int kNumFiles = 7;

struct Template {
  fs::path run;  // RUN_DIR; the checkpoint is RUN_DIR/checkpoints/ckpt-00000000
  fs::path dir;
  std::string names[kNumFiles];
  std::string bytes[kNumFiles];
};

std::string Record(int index, const std::string& bytes) {
  std::string r(1, static_cast<char>(index));
  const uint32_t len = static_cast<uint32_t>(bytes.size());
  r.append(reinterpret_cast<const char*>(&len), 4);
  return r + bytes;
}

const Template& GetTemplate() {
  static const Template* t = [] {
    auto* t = new Template;
    t->run = fs::temp_directory_path() / ("cotrain_fuzz_checkpoint_" + std::to_string(getpid()));
    t->dir = t->run / "checkpoints" / cotrain::CheckpointDirName(0);
    cotrain::Config cfg;
    cfg.model.hidden = {8};
    const std::string names[kNumFiles] = {cotrain::kCheckpointState,
                                          cotrain::kCheckpointConfig,
                                          cotrain::kCheckpointMarker,
                                          cotrain::CheckpointModelFile(cotrain::AgentId::kObserver),
                                          cotrain::CheckpointOptimFile(cotrain::AgentId::kObserver),
                                          cotrain::CheckpointModelFile(cotrain::AgentId::kTarget),
                                          cotrain::CheckpointOptimFile(cotrain::AgentId::kTarget)};
    for (int i = 0; i < kNumFiles; ++i) t->names[i] = names[i];
    // What CoTrainer::SaveCheckpoint writes (learner/co_trainer.cc), for a fresh trainer.
    t->bytes[0] =
        "{\n  \"counters\": {\"env_steps\": 4096, \"episodes\": 3, \"fragments\": 1, "
        "\"iterations\": 1, \"stale_fragments\": 0},\n  \"extra\": {\"dropped_steps\": 0, "
        "\"received_steps\": 4096},\n  \"kl_coeff\": {\"observer\": 0.2, \"target\": 0.2},\n"
        "  \"num_parameters\": {\"observer\": 1000, \"target\": 1000},\n  \"rng\": {\"observer\": "
        "\"00\", \"target\": \"00\"},\n  \"version\": 1\n}\n";
    t->bytes[1] = cotrain::DumpConfig(cfg);
    t->bytes[2] = cotrain::CheckpointDirName(0) + "\n";
    for (int i = 3; i < kNumFiles; ++i) t->bytes[i] = std::string(100 + i, 'x');
    if (const char* seeds = std::getenv("COTRAIN_FUZZ_CHECKPOINT_SEEDS")) {
      const fs::path out(seeds);
      fs::create_directories(out);
      auto write = [&](const std::string& name, const std::string& bytes) {
        std::ofstream(out / name, std::ios::binary) << bytes;
      };
      write("empty.bin", "");
      write("state.bin", Record(0, t->bytes[0]));
      write("config.bin", Record(1, t->bytes[1]));
      std::string sizes = cotrain::CheckpointDirName(0) + "\n";
      for (int i = 0; i < kNumFiles; ++i) {
        if (i != 2) sizes += names[i] + " " + std::to_string(t->bytes[i].size()) + "\n";
      }
      write("marker_sizes.bin", Record(2, sizes));
      write("marker_hash.bin",
            Record(2, cotrain::CheckpointDirName(0) + "\nstate.json " +
                          std::to_string(t->bytes[0].size()) + " 0123456789abcdef\n"));
      write("marker_wrong_size.bin", Record(2, cotrain::CheckpointDirName(0) + "\nstate.json 1\n"));
      write("state_wrong_types.bin", Record(0, "{\"version\": \"x\", \"counters\": []}"));
      write("config_huge_model.bin",
            Record(1, "model:\n  hidden: [4096, 4096, 4096, 4096, 4096, 4096, 4096, 4096]\n"));
      write("truncated_model.bin", Record(3, "xx"));
    }
    return t;
  }();
  return *t;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const Template& t = GetTemplate();
  std::string files[kNumFiles];
  for (int i = 0; i < kNumFiles; ++i) files[i] = t.bytes[i];
  size_t at = 0;
  while (at + 5 <= size) {
    const int index = data[at] % kNumFiles;
    uint32_t len = 0;
    std::memcpy(&len, data + at + 1, 4);  // little-endian hosts only (x86-64, arm64)
    at += 5;
    const size_t n = std::min<size_t>(len, size - at);
    files[index].assign(reinterpret_cast<const char*>(data + at), n);
    at += n;
  }
  std::error_code ec;
  fs::remove_all(t.run, ec);
  fs::create_directories(t.dir);
  for (int i = 0; i < kNumFiles; ++i) {
    std::ofstream(t.dir / t.names[i], std::ios::binary) << files[i];
  }

  const cotrain::Status complete = cotrain::CheckCheckpointComplete(t.dir.string());
  if (!complete.ok() && complete.message().empty()) std::abort();
  const cotrain::CheckpointScan scan = cotrain::ScanCheckpoints(t.run.string());
  // The scan agrees with the check of the one directory.
  if (scan.complete.size() != (complete.ok() ? 1u : 0u)) std::abort();
  if (scan.skipped.size() != (complete.ok() ? 0u : 1u)) std::abort();

  const cotrain::Result<cotrain::CheckpointState> st = cotrain::ParseCheckpointState(files[0]);
  if (!st.ok() && st.status().message().empty()) std::abort();
  if (st.ok()) {
    const cotrain::CheckpointState& s = *st;
    if (s.version < 0) std::abort();
    cotrain::VisitCounters(s.counters, [](const char*, int64_t v) {
      if (v < 0) std::abort();
    });
    cotrain::VisitRunCounters(s.extra, [](const char*, int64_t v) {
      if (v < 0) std::abort();
    });
    for (const double k : s.kl_coeff) {
      if (!std::isfinite(k) || k < 0.0) std::abort();
    }
  }

  const cotrain::Result<cotrain::Config> cfg = cotrain::LoadCheckpointConfig(t.dir.string());
  if (!cfg.ok() && cfg.status().message().empty()) std::abort();
  if (cfg.ok() && (cfg->model.hidden.size() > 32 || cfg->model.vf_hidden.size() > 32)) std::abort();
  return 0;
}
