// What every main() of the project does the same way: the last line of defence (an exception that
// no code turned into a status still ends the process with one line naming it and exit 1, never
// std::terminate's abort), the stop flag set by SIGINT/SIGTERM, and the process's CPU time.
#pragma once

#include <spdlog/sinks/base_sink.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>
#include <sys/resource.h>

#include <atomic>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <memory>
#include <mutex>
#include <string>

#include "common/util/status.h"

namespace cotrain {

// Prints "program: error: message" on one line of stderr (line breaks become "; "); returns
// `code`. The one format of every error of the three binaries.
inline int ErrorExit(const std::string& program, const std::string& message, int code = 2) {
  std::string line = message;
  for (size_t i = 0; (i = line.find('\n', i)) != std::string::npos;) line.replace(i, 1, "; ");
  std::fprintf(stderr, "%s: error: %s\n", program.c_str(), line.c_str());
  std::fflush(stderr);
  return code;
}

// The exit code of a failed Status at a process's edge (README, "Exit codes"): 2 for bad input
// (InvalidArgument), 1 for a failure while working.
inline int ExitCodeFor(const Status& st) {
  return st.code() == StatusCode::kInvalidArgument ? 2 : 1;
}

// The default logger of a binary: info and warnings on stdout as "[time] [level] ...", errors
// (spdlog::error, critical) on stderr in the one error format, "program: error: ...".
class ErrorLineSink final : public spdlog::sinks::base_sink<std::mutex> {
 public:
  explicit ErrorLineSink(std::string program)
      : program_(std::move(program)),
        below_(std::make_shared<spdlog::sinks::stdout_color_sink_mt>()) {}

 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override {
    if (msg.level >= spdlog::level::err) {
      ErrorExit(program_, std::string(msg.payload.data(), msg.payload.size()));
    } else {
      below_->log(msg);
    }
  }
  void flush_() override {
    below_->flush();
    std::fflush(stderr);
  }

 private:
  std::string program_;
  std::shared_ptr<spdlog::sinks::sink> below_;
};

inline void InstallErrorLineLogger(const char* program) {
  auto logger = std::make_shared<spdlog::logger>("", std::make_shared<ErrorLineSink>(program));
  logger->set_level(spdlog::default_logger()->level());
  spdlog::set_default_logger(std::move(logger));
}

// Returns body(argc, argv), or 1 after "<name>: internal error: <what>" on stderr. Installs the
// logger of ErrorLineSink first.
inline int GuardedMain(const char* name, int (*body)(int, char**), int argc, char** argv) {
  InstallErrorLineLogger(name);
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
