// One Session stream of the cotrain.v1 protocol (rpc Learner.Session) on gRPC's client callback
// API: fragments go up, weight versions, fragment acknowledgements and Stop come down.
//
// Two parties use it. gRPC's callback threads run the reactions (OnReadDone, OnWriteDone,
// OnDone), which only record what happened and wake the sampling thread; they never block. The
// sampling thread (the one that constructed the stream) asks Await() what to do next, hands
// fragments to Write() and ends the call with Close(). One read is outstanding from the start
// until the read side ends; at most one write is outstanding at a time.
#pragma once

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "cotrain/v1/learner.grpc.pb.h"

namespace cotrain::actor {

// What the sampling thread is to do next (SessionStream::Await), in order of precedence.
enum class Turn {
  kStop,          // the learner sent Stop (reason: SessionStream::stop_reason())
  kLocalStop,     // the process's stop flag is set
  kEnded,         // the stream ended without Stop (read side closed or a write failed)
  kApplyWeights,  // a weight version newer than the last one taken arrived
  kSample,        // flow control admits one more fragment
};

class SessionStream final
    : public grpc::ClientBidiReactor<cotrain::v1::RolloutFragment, cotrain::v1::LearnerMessage> {
 public:
  using Metadata = std::vector<std::pair<std::string, std::string>>;
  using Clock = std::chrono::steady_clock;

  // Fragments written and their env steps (E * L each), counted when gRPC reports the write done.
  struct Written {
    int64_t fragments = 0;
    int64_t env_steps = 0;
  };

  // Longest wait of Close() for the outstanding write and then for the learner to finish the call
  // after the half-close, before it cancels the call.
  static constexpr std::chrono::seconds kCloseGrace{3};
  // Longest time a wait goes without looking at the stop flag (set by a signal handler, so it
  // cannot wake a condition variable).
  static constexpr std::chrono::milliseconds kStopCheckInterval{50};

  // Starts the call on `stub` with `metadata` (e.g. the token, the actor id). At most
  // `max_unacked` fragments (values below 1 count as 1) are unacknowledged before Await stops
  // admitting fragments. `stop` (may be nullptr) is the process's stop flag; it must outlive this.
  SessionStream(cotrain::v1::Learner::Stub* stub, const Metadata& metadata, int max_unacked,
                const std::atomic<bool>* stop);
  // Cancels the call if Close() was not called; returns only after OnDone.
  ~SessionStream() override;
  SessionStream(const SessionStream&) = delete;
  SessionStream& operator=(const SessionStream&) = delete;

  // Blocks until there is something to do (see Turn). With kApplyWeights the newest version is
  // moved into *weights; versions that arrived before it and were not taken are dropped. kSample
  // comes only when `may_sample` (the caller holds weights it may sample with), no write is
  // outstanding and fewer than max_unacked written fragments are unacknowledged.
  Turn Await(bool may_sample, cotrain::v1::WeightsUpdate* weights);

  // The sequence number the next fragment must carry: 0, 1, 2, ... per stream.
  uint64_t next_sequence() const;

  // Starts writing *fragment, which is swapped with the stream's buffer: *fragment gets back an
  // earlier message whose buffers the caller may reuse. Only after Await returned kSample, with
  // fragment->sequence() == next_sequence(). `env_steps` is what Written counts for it.
  void Write(cotrain::v1::RolloutFragment* fragment, int64_t env_steps);

  // Ends the call and returns its final status. With `cancel`, cancels at once. Otherwise waits
  // for the outstanding write, half-closes and waits for the learner to finish the call, and
  // cancels when that takes longer than kCloseGrace or the stop flag gets set. Call at most once.
  grpc::Status Close(bool cancel);

  // The reason the learner gave with Stop ("" before Stop).
  std::string stop_reason() const;
  // Final once Close() returned.
  Written written() const;

  void OnReadDone(bool ok) override;
  void OnWriteDone(bool ok) override;
  void OnDone(const grpc::Status& status) override;

 private:
  bool Stopped() const { return stop_ != nullptr && stop_->load(); }
  // The Turn due now, or nullopt when the sampling thread has to wait.
  std::optional<Turn> NextTurnLocked(bool may_sample) const;
  // Stores what one message from the learner says.
  void RecordLocked(cotrain::v1::LearnerMessage* message);
  // Waits until `done()`, the stop flag or `deadline`, whichever comes first; returns done().
  template <class Done>
  bool WaitLocked(std::unique_lock<std::mutex>& lock, Clock::time_point deadline, Done done);
  // Close() without cancel: the half-close after the outstanding write, or a cancel when that
  // write does not complete by `deadline`.
  void HalfClose(Clock::time_point deadline);
  // Waits for OnDone, cancelling the call at `deadline` (or on the stop flag); returns the status.
  grpc::Status AwaitDone(Clock::time_point deadline);

  const int max_unacked_;
  const std::atomic<bool>* const stop_;
  grpc::ClientContext context_;
  cotrain::v1::LearnerMessage in_;    // owned by the one outstanding read
  cotrain::v1::RolloutFragment out_;  // owned by gRPC while writing_, else by the sampling thread
  bool closed_ = false;               // Close() was called; sampling thread only

  mutable std::mutex mu_;
  std::condition_variable cv_;  // notified whenever a member guarded by mu_ changes
  // Guarded by mu_:
  std::optional<cotrain::v1::WeightsUpdate> weights_;  // newest version not yet taken by Await
  int64_t acked_ = -1;                                 // highest sequence the learner acknowledged
  uint64_t sent_ = 0;          // writes started, i.e. the next sequence number
  bool writing_ = false;       // a write is outstanding
  int64_t writing_steps_ = 0;  // env steps of the outstanding write
  Written written_;
  bool stop_received_ = false;
  std::string stop_reason_;
  bool read_done_ = false;     // the read side ended: the learner finished or the call broke
  bool write_failed_ = false;  // a write reported failure: the call is over
  bool done_ = false;          // OnDone ran; nothing of gRPC touches this object any more
  grpc::Status status_;        // the call's final status, set by OnDone
};

}  // namespace cotrain::actor
