#include "learner/server/log_limiter.h"

namespace cotrain::server {

bool LogLimiter::Allow(Clock::time_point now, int64_t* suppressed_before) {
  std::lock_guard<std::mutex> l(mu_);
  if (!started_ || now - window_start_ >= window_) {
    started_ = true;
    window_start_ = now;
    in_window_ = 0;
  }
  if (in_window_ >= burst_) {
    ++suppressed_;
    return false;
  }
  ++in_window_;
  if (suppressed_before) *suppressed_before = suppressed_;
  suppressed_ = 0;
  return true;
}

}  // namespace cotrain::server
