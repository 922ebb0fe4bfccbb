// Bounded queue between the gRPC edge and the trainer. Producers never block a gRPC thread: a
// push into a full queue fails and the caller (a Session reactor) stops reading from its stream
// until the trainer frees space and calls it back, which is what slows a producing actor down
// (gRPC flow control). Memory is bounded by capacity fragments plus one pending per session.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <mutex>
#include <string>

#include "common/rollout/fragment.h"

namespace cotrain::server {

struct QueuedFragment {
  Fragment fragment;
  std::string actor_id;
  uint64_t sequence = 0;
};

class RolloutQueue {
 public:
  explicit RolloutQueue(size_t capacity) : capacity_(capacity) {}

  // Called (outside the queue's lock) after a pop made space.
  void set_on_space(std::function<void()> f) { on_space_ = std::move(f); }

  // Non-blocking: false when full (the item is left untouched).
  bool TryPush(QueuedFragment& item) {
    std::lock_guard<std::mutex> l(mu_);
    if (closed_ || items_.size() >= capacity_) return false;
    items_.push_back(std::move(item));
    cv_.notify_one();
    return true;
  }

  // Waits up to `timeout` for an item.
  bool PopFor(QueuedFragment* out, std::chrono::milliseconds timeout) {
    {
      std::unique_lock<std::mutex> l(mu_);
      if (!cv_.wait_for(l, timeout, [&] { return !items_.empty(); })) return false;
      *out = std::move(items_.front());
      items_.pop_front();
    }
    if (on_space_) on_space_();
    return true;
  }

  // Empties the queue (shutdown) and refuses further pushes. Returns the number discarded.
  size_t Close() {
    std::lock_guard<std::mutex> l(mu_);
    closed_ = true;
    const size_t n = items_.size();
    items_.clear();
    return n;
  }

  size_t size() const {
    std::lock_guard<std::mutex> l(mu_);
    return items_.size();
  }
  size_t capacity() const { return capacity_; }

 private:
  const size_t capacity_;
  mutable std::mutex mu_;
  std::condition_variable cv_;        // items available
  std::deque<QueuedFragment> items_;  // guarded by mu_
  bool closed_ = false;               // guarded by mu_
  std::function<void()> on_space_;    // set before use, then read-only
};

}  // namespace cotrain::server
