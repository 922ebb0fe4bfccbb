// One task at a time handed from an owner thread to a helper thread that may or may not be free:
// AgentLearner offers the second half of each minibatch's gradient here, and the other agent's
// update thread, once its own agent is done, computes it (learner/co_trainer.cc). Whoever runs a
// task, it is the same task on the same data, so results do not depend on the threads or their
// timing. A helper with nothing to do, and an owner waiting for its task, poll for at most
// kSpin (30 us) and then sleep on a condition variable, so a thread waits without a syscall
// between two minibatches but never burns a core for longer. Torch-free.
//
// Contract: one owner thread calls Offer then Finish, in pairs, and nothing else runs the task
// in between; any number of Serve calls (normally one helper) may run at once; Open and Close
// bracket the time in which Serve may take tasks (Close makes every Serve return).
#pragma once

#include <immintrin.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <mutex>

namespace cotrain {

class HelpSlot {
 public:
  // Owner: makes `task` available to a helper. `*task` must stay valid until Finish returns.
  void Offer(const std::function<void()>* task) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      task_ = task;
      state_.store(State::kOffered, std::memory_order_release);
    }
    serve_cv_.notify_one();
  }

  // Owner: runs the offered task on this thread if no helper has taken it, else waits until the
  // helper has finished it. Afterwards the slot is empty.
  void Finish() {
    std::unique_lock<std::mutex> lock(mu_);
    if (state_ == State::kOffered && leave_to_helper_for_testing_) {
      // Tests: give a helper up to kLeaveToHelperLimit to take it. None came: this task and the
      // rest run here at once, and run_by_owner() tells the test.
      serve_cv_.notify_one();
      if (!done_cv_.wait_for(lock, kLeaveToHelperLimit,
                             [&] { return state_ != State::kOffered; })) {
        leave_to_helper_for_testing_ = false;
      }
    }
    if (state_ == State::kOffered) {
      state_.store(State::kEmpty, std::memory_order_relaxed);
      const std::function<void()>* task = task_;
      task_ = nullptr;
      ++run_by_owner_;
      lock.unlock();
      (*task)();
      return;
    }
    lock.unlock();
    SpinBriefly([&] { return state_.load(std::memory_order_acquire) == State::kDone; });
    lock.lock();
    done_cv_.wait(lock, [&] { return state_ == State::kDone; });
    state_.store(State::kEmpty, std::memory_order_relaxed);
    task_ = nullptr;
  }

  // The slot takes helpers from now on (before the owner's work begins).
  void Open() {
    std::lock_guard<std::mutex> lock(mu_);
    open_.store(true, std::memory_order_release);
  }
  // No more helpers: every Serve returns (once the task it runs, if any, is done).
  void Close() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      open_.store(false, std::memory_order_release);
    }
    serve_cv_.notify_all();
  }

  // Helper: runs the tasks offered until the slot is closed; returns at once if it is not open.
  void Serve() {
    const auto ready = [&] { return !open_ || state_ == State::kOffered; };
    std::unique_lock<std::mutex> lock(mu_);
    while (true) {
      if (!ready()) {
        lock.unlock();
        SpinBriefly(ready);
        lock.lock();
      }
      serve_cv_.wait(lock, ready);
      if (state_ != State::kOffered) return;  // closed, nothing left to take
      state_.store(State::kTaken, std::memory_order_relaxed);
      const std::function<void()>* task = task_;
      lock.unlock();
      (*task)();
      lock.lock();
      state_.store(State::kDone, std::memory_order_release);
      ++run_by_helper_;
      done_cv_.notify_one();
    }
  }

  // Tests only: Finish waits (up to kLeaveToHelperLimit) for a helper to take a task rather than
  // run it on the owner's thread, so that a test can know every task was a helper's
  // (run_by_owner() == 0). Set it on one slot only, whose helper does not wait for its owner:
  // two owners each waiting for the other's thread would stall until the limit.
  void set_leave_to_helper_for_testing(bool on) {
    std::lock_guard<std::mutex> lock(mu_);
    leave_to_helper_for_testing_ = on;
  }

  // Tasks run so far by a helper and by the owner itself (for tests and the log).
  int64_t run_by_helper() const {
    std::lock_guard<std::mutex> lock(mu_);
    return run_by_helper_;
  }
  int64_t run_by_owner() const {
    std::lock_guard<std::mutex> lock(mu_);
    return run_by_owner_;
  }

 private:
  enum class State { kEmpty, kOffered, kTaken, kDone };
  // A wait shorter than this is caught by polling (a pause instruction between looks, no
  // syscall), not by sleeping: between two minibatches the owner needs ~10-20 us (Adam, the next
  // rows), and a futex wake-up costs about as much again on each side. Longer waits sleep.
  static constexpr std::chrono::nanoseconds kSpin{30000};
  static constexpr std::chrono::seconds kLeaveToHelperLimit{20};
  template <class Ready>
  static void SpinBriefly(Ready&& ready) {
    const auto end = std::chrono::steady_clock::now() + kSpin;
    for (int i = 1;; ++i) {
      if (ready()) return;
      _mm_pause();
      if (i % 64 == 0 && std::chrono::steady_clock::now() >= end) return;
    }
  }
  mutable std::mutex mu_;
  std::condition_variable serve_cv_;  // a task offered, or the slot closed
  std::condition_variable done_cv_;   // a helper finished the task
  // Written under mu_; state_ and open_ are also read without it while spinning.
  std::atomic<State> state_{State::kEmpty};
  const std::function<void()>* task_ = nullptr;
  std::atomic<bool> open_{false};
  int64_t run_by_helper_ = 0, run_by_owner_ = 0;
  bool leave_to_helper_for_testing_ = false;
};

}  // namespace cotrain
