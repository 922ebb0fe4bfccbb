// A rate limit for the log lines of refused calls (a peer retrying a wrong token must not flood the
// learner's log). Torch-free.
#pragma once

#include <chrono>
#include <cstdint>
#include <mutex>

namespace cotrain::server {

// Allows at most `burst` events per `window`; counts the rest. Thread-safe. Time is passed in
// so that tests need no clock.
class LogLimiter {
 public:
  using Clock = std::chrono::steady_clock;
  LogLimiter(int burst, Clock::duration window) : burst_(burst), window_(window) {}
  // True if this event may be logged. `*suppressed_before` receives the number of events refused
  // since the last allowed one (to say "N more not logged"), when allowed.
  bool Allow(Clock::time_point now, int64_t* suppressed_before);

 private:
  const int burst_;
  const Clock::duration window_;
  std::mutex mu_;
  Clock::time_point window_start_{};  // guarded by mu_
  int in_window_ = 0;                 // guarded by mu_
  int64_t suppressed_ = 0;            // guarded by mu_
  bool started_ = false;              // guarded by mu_
};

}  // namespace cotrain::server
