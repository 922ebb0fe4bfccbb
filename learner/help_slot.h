// One task at a time handed from an owner thread to a helper thread that may or may not be free:
// AgentLearner offers the second half of each minibatch's gradient here, and the other agent's
// update thread, once its own agent is done, computes it (learner/co_trainer.cc). Whoever runs a
// task, it is the same task on the same data, so results do not depend on the threads or their
// timing. No thread ever spins: a helper with nothing to do, and an owner waiting for its task,
// sleep on a condition variable. Torch-free.
//
// Contract: one owner thread calls Offer then Finish, in pairs, and nothing else runs the task
// in between; any number of Serve calls (normally one helper) may run at once; Open and Close
// bracket the time in which Serve may take tasks (Close makes every Serve return).
#pragma once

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
      state_ = State::kOffered;
    }
    serve_cv_.notify_one();
  }

  // Owner: runs the offered task on this thread if no helper has taken it, else waits until the
  // helper has finished it. Afterwards the slot is empty.
  void Finish() {
    std::unique_lock<std::mutex> lock(mu_);
    if (state_ == State::kOffered) {
      state_ = State::kEmpty;
      const std::function<void()>* task = task_;
      task_ = nullptr;
      ++run_by_owner_;
      lock.unlock();
      (*task)();
      return;
    }
    done_cv_.wait(lock, [&] { return state_ == State::kDone; });
    state_ = State::kEmpty;
    task_ = nullptr;
  }

  // The slot takes helpers from now on (before the owner's work begins).
  void Open() {
    std::lock_guard<std::mutex> lock(mu_);
    open_ = true;
  }
  // No more helpers: every Serve returns (once the task it runs, if any, is done).
  void Close() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      open_ = false;
    }
    serve_cv_.notify_all();
  }

  // Helper: runs the tasks offered until the slot is closed; returns at once if it is not open.
  void Serve() {
    std::unique_lock<std::mutex> lock(mu_);
    while (true) {
      serve_cv_.wait(lock, [&] { return !open_ || state_ == State::kOffered; });
      if (state_ != State::kOffered) return;  // closed, nothing left to take
      state_ = State::kTaken;
      const std::function<void()>* task = task_;
      lock.unlock();
      (*task)();
      lock.lock();
      state_ = State::kDone;
      ++run_by_helper_;
      done_cv_.notify_one();
    }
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
  mutable std::mutex mu_;
  std::condition_variable serve_cv_;  // a task offered, or the slot closed
  std::condition_variable done_cv_;   // a helper finished the task
  // Guarded by mu_:
  State state_ = State::kEmpty;
  const std::function<void()>* task_ = nullptr;
  bool open_ = false;
  int64_t run_by_helper_ = 0, run_by_owner_ = 0;
};

}  // namespace cotrain
