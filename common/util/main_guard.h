// What every main() of the project does the same way: the last line of defence (an exception that
// no code turned into a status still ends the process with one line naming it and exit 1, never
// std::terminate's abort), the stop flag set by SIGINT/SIGTERM, and the process's CPU time.
#pragma once

#include <spdlog/spdlog.h>
#include <sys/resource.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <exception>

namespace cotrain {

// Returns body(argc, argv), or 1 after "<name>: internal error: <what>" on stderr.
inline int GuardedMain(const char* name, int (*body)(int, char**), int argc, char** argv) {
  try {
    return body(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: internal error: %s\n", name, e.what());
  } catch (...) {
    std::fprintf(stderr, "%s: internal error (unknown exception)\n", name);
  }
  return 1;
}

// Ends the process with `rc` once main's work is done: stdio and every spdlog logger flushed, and
// then no static destructors. Those only free memory, and LibTorch's unregister each of its
// thousands of operators: ~8% of a `cotrain-learner --help` (perf), ~50 ms at every exit. Every
// file of a run is closed before body() returns (its objects are body's locals).
[[noreturn]] inline void ExitWithoutTeardown(int rc) {
  spdlog::shutdown();
  std::fflush(nullptr);
  std::_Exit(rc);
}

// The flag that SIGINT and SIGTERM set (installed on the first call; the same flag after).
inline std::atomic<bool>* InstallStopSignals() {
  static std::atomic<bool> stop{false};
  static const bool installed = [] {
    const auto on_signal = [](int) { stop.store(true); };
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    return true;
  }();
  (void)installed;
  return &stop;
}

// This process's CPU time so far, in seconds.
struct CpuTimes {
  double user = 0.0;
  double system = 0.0;
};
inline CpuTimes ProcessCpuTimes() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return {u.ru_utime.tv_sec + u.ru_utime.tv_usec * 1e-6,
          u.ru_stime.tv_sec + u.ru_stime.tv_usec * 1e-6};
}

}  // namespace cotrain
