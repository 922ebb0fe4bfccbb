#include "learner/server/session_hub.h"

#include <spdlog/spdlog.h>

#include <algorithm>

namespace cotrain::server {

using cotrain::v1::LearnerMessage;

SessionHub::SessionHub(size_t queue_capacity) : queue_(std::max<size_t>(1, queue_capacity)) {
  queue_.set_on_space([this] { OnQueueSpace(); });
}

void SessionHub::PublishWeights(std::shared_ptr<const LearnerMessage> msg, int64_t version) {
  std::lock_guard<std::recursive_mutex> l(mu_);
  current_version_ = version;
  weights_msg_ = std::move(msg);
  for (SessionPeer* p : sessions_) p->WriteNextLocked();
}

void SessionHub::Ack(const std::string& actor_id, uint64_t sequence) {
  std::lock_guard<std::recursive_mutex> l(mu_);
  for (SessionPeer* p : sessions_) {
    if (p->actor_id() == actor_id) p->AckLocked(sequence);
  }
}

void SessionHub::BeginStop(std::shared_ptr<const LearnerMessage> msg) {
  std::lock_guard<std::recursive_mutex> l(mu_);
  if (stop_msg_) return;
  stop_msg_ = std::move(msg);
  counters_.fragments_discarded += static_cast<int64_t>(queue_.Close());
  std::vector<SessionPeer*> parked;
  parked.swap(parked_);
  for (SessionPeer* p : parked) {
    if (sessions_.count(p)) p->DrainLocked();
  }
  for (SessionPeer* p : sessions_) p->WriteNextLocked();
}

void SessionHub::CancelAllSessions(const grpc::Status& status) {
  std::lock_guard<std::recursive_mutex> l(mu_);
  // FinishLocked may end a session inline; iterate over a copy.
  const std::vector<SessionPeer*> all(sessions_.begin(), sessions_.end());
  for (SessionPeer* p : all) p->FinishLocked(status);
}

size_t SessionHub::NumSessions() const {
  std::lock_guard<std::recursive_mutex> l(mu_);
  return sessions_.size();
}

size_t SessionHub::NumRegisteredActors() const {
  std::lock_guard<std::recursive_mutex> l(mu_);
  return actors_.size();
}

bool SessionHub::AllActorsStopped() const {
  std::lock_guard<std::recursive_mutex> l(mu_);
  if (!stop_msg_ || !sessions_.empty()) return false;
  for (const auto& [id, info] : actors_) {
    if (!info.stopped) return false;
  }
  return true;
}

std::optional<std::string> SessionHub::RegisterActor(ActorInfo info, std::string* stop_reason) {
  std::lock_guard<std::recursive_mutex> l(mu_);
  if (stop_msg_) {
    *stop_reason = stop_msg_->stop().reason();
    return std::nullopt;
  }
  std::string id = "actor-" + std::to_string(++next_actor_);
  actors_[id] = std::move(info);
  return id;
}

void SessionHub::OpenLocked(SessionPeer* peer) {
  sessions_.insert(peer);
  counters_.sessions_opened++;
}

bool SessionHub::ActorShapesLocked(const std::string& actor_id, ExpectedShapes* shapes) const {
  const auto it = actors_.find(actor_id);
  if (it == actors_.end()) return false;
  *shapes = it->second.shapes;
  return true;
}

SessionHub::PushOutcome SessionHub::PushLocked(SessionPeer* peer, QueuedFragment* fragment,
                                               bool already_parked) {
  if (stop_msg_) return PushOutcome::kStopping;  // the queue is closed
  const int64_t steps = fragment->fragment.env_steps();
  if (queue_.TryPush(*fragment)) {
    counters_.fragments_received++;
    counters_.steps_received += steps;
    return PushOutcome::kQueued;
  }
  if (!already_parked) counters_.backpressure_waits++;
  parked_.push_back(peer);
  return PushOutcome::kParked;
}

std::shared_ptr<const LearnerMessage> SessionHub::NextMessageLocked(int64_t sent_version,
                                                                    bool* is_stop) const {
  *is_stop = stop_msg_ != nullptr;
  if (stop_msg_) return stop_msg_;
  if (weights_msg_ && weights_msg_->weights().version() > sent_version) return weights_msg_;
  return nullptr;
}

void SessionHub::Close(SessionPeer* peer, bool lost) {
  std::lock_guard<std::recursive_mutex> l(mu_);
  sessions_.erase(peer);
  parked_.erase(std::remove(parked_.begin(), parked_.end(), peer), parked_.end());
  if (peer->stop_delivered()) {
    auto it = actors_.find(peer->actor_id());
    if (it != actors_.end()) it->second.stopped = true;
  }
  if (!stop_msg_) {
    counters_.sessions_ended_early++;
    spdlog::warn("actor session '{}' ended before the stop ({}); training goes on with the others",
                 peer->actor_id(), lost ? "cancelled or broken" : "closed by the actor");
  }
  if (lost) {
    counters_.sessions_lost++;
    spdlog::warn(
        "an actor session was lost (cancelled or broken connection); "
        "the fragment it was sending, if any, is lost");
  } else {
    counters_.sessions_closed++;
  }
}

void SessionHub::CountRefusal(const Status& s) {
  counters_.fragments_refused++;
  CountRefusedCode(s);
}

void SessionHub::CountHelloRefusal(const Status& s) {
  counters_.hellos_refused++;
  CountRefusedCode(s);
}

void SessionHub::CountRefusedCode(const Status& s) {
  if (s.code() == StatusCode::kFailedPrecondition) {
    counters_.refused_failed_precondition++;
  } else {
    counters_.refused_invalid_argument++;
  }
}

void SessionHub::OnQueueSpace() {
  std::lock_guard<std::recursive_mutex> l(mu_);
  if (parked_.empty()) return;
  std::vector<SessionPeer*> parked;
  parked.swap(parked_);
  for (SessionPeer* p : parked) {
    if (sessions_.count(p)) p->RetryPushLocked();
  }
}

}  // namespace cotrain::server
