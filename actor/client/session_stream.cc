#include "actor/client/session_stream.h"

#include <algorithm>

namespace cotrain::actor {

namespace v1 = cotrain::v1;

SessionStream::SessionStream(v1::Learner::Stub* stub, const Metadata& metadata, int max_unacked,
                             const std::atomic<bool>* stop)
    : max_unacked_(std::max(1, max_unacked)), stop_(stop) {
  for (const auto& [key, value] : metadata) context_.AddMetadata(key, value);
  stub->async()->Session(&context_, this);
  AddHold();  // writes come from the sampling thread, not from reactions; released in Close()
  StartRead(&in_);
  StartCall();
}

SessionStream::~SessionStream() {
  if (!closed_) Close(/*cancel=*/true);
}

Turn SessionStream::Await(bool may_sample, v1::WeightsUpdate* weights) {
  std::unique_lock<std::mutex> lock(mu_);
  std::optional<Turn> turn;
  while (!(turn = NextTurnLocked(may_sample))) cv_.wait_for(lock, kStopCheckInterval);
  if (*turn == Turn::kApplyWeights) {
    *weights = std::move(*weights_);
    weights_.reset();
  }
  return *turn;
}

std::optional<Turn> SessionStream::NextTurnLocked(bool may_sample) const {
  if (stop_received_) return Turn::kStop;
  if (Stopped()) return Turn::kLocalStop;
  if (read_done_ || write_failed_) return Turn::kEnded;
  if (weights_) return Turn::kApplyWeights;
  const int64_t unacked = static_cast<int64_t>(sent_) - 1 - acked_;
  if (may_sample && !writing_ && unacked < max_unacked_) return Turn::kSample;
  return std::nullopt;
}

uint64_t SessionStream::next_sequence() const {
  std::lock_guard<std::mutex> lock(mu_);
  return sent_;
}

void SessionStream::Write(v1::RolloutFragment* fragment, int64_t env_steps) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    out_.Swap(fragment);
    writing_ = true;
    writing_steps_ = env_steps;
    sent_++;
  }
  StartWrite(&out_);
}

grpc::Status SessionStream::Close(bool cancel) {
  closed_ = true;
  const Clock::time_point deadline = Clock::now() + kCloseGrace;
  if (cancel) {
    context_.TryCancel();
  } else {
    HalfClose(deadline);
  }
  RemoveHold();  // the sampling thread starts no more operations
  return AwaitDone(deadline);
}

void SessionStream::HalfClose(Clock::time_point deadline) {
  std::unique_lock<std::mutex> lock(mu_);
  const bool idle = WaitLocked(lock, deadline, [this] { return !writing_; });
  // After a failed operation gRPC accepts no further ones, and a finished call needs no
  // half-close.
  const bool open = !read_done_ && !write_failed_;
  lock.unlock();
  if (!idle) {
    context_.TryCancel();
  } else if (open) {
    StartWritesDone();
  }
}

grpc::Status SessionStream::AwaitDone(Clock::time_point deadline) {
  std::unique_lock<std::mutex> lock(mu_);
  if (!WaitLocked(lock, deadline, [this] { return done_; })) {
    lock.unlock();
    context_.TryCancel();
    lock.lock();
    cv_.wait(lock, [this] { return done_; });
  }
  return status_;
}

template <class Done>
bool SessionStream::WaitLocked(std::unique_lock<std::mutex>& lock, Clock::time_point deadline,
                               Done done) {
  while (!done() && !Stopped()) {
    const Clock::time_point now = Clock::now();
    if (now >= deadline) break;
    cv_.wait_until(lock, std::min(deadline, now + kStopCheckInterval));
  }
  return done();
}

std::string SessionStream::stop_reason() const {
  std::lock_guard<std::mutex> lock(mu_);
  return stop_reason_;
}

SessionStream::Written SessionStream::written() const {
  std::lock_guard<std::mutex> lock(mu_);
  return written_;
}

void SessionStream::RecordLocked(v1::LearnerMessage* message) {
  switch (message->kind_case()) {
    case v1::LearnerMessage::kWeights:
      weights_ = std::move(*message->mutable_weights());
      break;
    case v1::LearnerMessage::kAck:
      acked_ = std::max(acked_, static_cast<int64_t>(message->ack().sequence()));
      break;
    case v1::LearnerMessage::kStop:
      stop_received_ = true;
      stop_reason_ = message->stop().reason();
      break;
    case v1::LearnerMessage::KIND_NOT_SET:
      break;
  }
}

void SessionStream::OnReadDone(bool ok) {
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (ok) {
      RecordLocked(&in_);
    } else {
      read_done_ = true;
    }
    cv_.notify_all();
  }
  if (ok) StartRead(&in_);
}

void SessionStream::OnWriteDone(bool ok) {
  std::lock_guard<std::mutex> lock(mu_);
  writing_ = false;
  if (ok) {
    written_.fragments++;
    written_.env_steps += writing_steps_;
  } else {
    write_failed_ = true;
  }
  cv_.notify_all();
}

void SessionStream::OnDone(const grpc::Status& status) {
  // Notified under the lock: once the sampling thread sees done_ it may destroy this object.
  std::lock_guard<std::mutex> lock(mu_);
  status_ = status;
  done_ = true;
  cv_.notify_all();
}

}  // namespace cotrain::actor
