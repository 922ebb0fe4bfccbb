// Configuration of the distributed service: the learner's server and the actors; every key
// declared once in its VisitFields.
#pragma once

#include "common/config/fields.h"
#include "common/util/status.h"

namespace cotrain {

struct ServiceConfig {
  int max_policy_lag = 1;  // fragments acted this many versions behind are still trained on
  bool sync = false;       // RLlib's strictly on-policy loop
  int rollout_queue_fragments = 2;  // bounded queue between the gRPC edge and the trainer
  int max_unacked_fragments = 1;    // per actor: fragments sent but not yet queued by the learner
  int max_message_mb = 64;          // gRPC message size limit on both ends, MiB
};

template <class V>
void VisitFields(ServiceConfig& c, V& v) {
  v("max_policy_lag", c.max_policy_lag, Bounds::Closed(0, 1000), "versions of lag trained on");
  v("sync", c.sync, Bounds::Any(), "strictly on-policy");
  v("rollout_queue_fragments", c.rollout_queue_fragments, Bounds::Closed(1, 100000),
    "rollout queue capacity, fragments");
  v("max_unacked_fragments", c.max_unacked_fragments, Bounds::Closed(1, 1000),
    "per actor: fragments in flight before it waits for an acknowledgement");
  v("max_message_mb", c.max_message_mb, Bounds::Closed(1, 1024), "gRPC message size limit, MiB");
}

struct Config;
Status ValidateServiceConfig(const Config& c);

}  // namespace cotrain
