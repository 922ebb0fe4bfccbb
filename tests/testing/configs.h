// Configs shared by the tests: small models and batches, so that a test trains in well under a
// second per iteration. A test changes what it needs on the copy it gets.
#pragma once

#include <cstdint>

#include "common/config/config.h"

namespace cotrain::testing {

// 16x16 policy and value MLPs, 2 epochs of minibatches of 64, train batches of `batch` env steps
// in fragments of `fragment_length` steps; `seed` the run's seed.
inline Config SmallTrainingConfig(uint64_t seed, int fragment_length, int batch) {
  Config c;
  c.seed = seed;
  c.model.hidden = {16, 16};
  c.model.vf_hidden = {16, 16};
  c.train.fragment_length = fragment_length;
  c.ppo.num_sgd_iter = 2;
  c.ppo.sgd_minibatch_size = 64;
  c.ppo.train_batch_size = batch;
  return c;
}

// A learner process for the service tests: `steps` env steps in batches of 512 (fragments of 16
// steps), a checkpoint every 3 iterations, one thread, a queue of 2 fragments.
inline Config TinyServiceConfig(long long steps) {
  Config c;
  c.train.fragment_length = 16;
  c.train.total_steps = steps;
  c.train.checkpoint_every = 3;
  c.train.num_threads = 1;
  c.ppo.train_batch_size = 512;
  c.ppo.sgd_minibatch_size = 256;
  c.ppo.num_sgd_iter = 2;
  c.service.rollout_queue_fragments = 2;
  return c;
}

// The in-process gRPC edge tests: 8-step fragments and a 1 MiB message limit, so that an oversized
// message is easy to make.
inline Config EdgeConfig() {
  Config c;
  c.train.fragment_length = 8;
  c.service.max_message_mb = 1;
  return c;
}

}  // namespace cotrain::testing
