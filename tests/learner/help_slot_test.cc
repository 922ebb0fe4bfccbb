// The second half of a minibatch on another thread (learner/help_slot.h, AgentLearner,
// CoTrainer): every offered task runs exactly once, on the helper or on the owner; nobody hangs
// when the slot closes; and the weights a run trains are the same bits with one thread, with two
// agent threads helping each other, and with a thread that only helps.
#include "learner/help_slot.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <functional>
#include <future>
#include <thread>
#include <vector>

#include "actor/sampler.h"
#include "learner/co_trainer.h"
#include "tests/testing/configs.h"

namespace cotrain {
namespace {

using Clock = std::chrono::steady_clock;

TEST(HelpSlot, EveryOfferedTaskRunsOnceOnTheHelperOrTheOwner) {
  HelpSlot slot;
  slot.Open();
  std::thread helper([&] { slot.Serve(); });
  constexpr int kTasks = 5000;
  std::vector<int> runs(kTasks, 0);
  for (int i = 0; i < kTasks; ++i) {
    const std::function<void()> task = [&runs, i] { ++runs[static_cast<size_t>(i)]; };
    slot.Offer(&task);
    if (i % 2 == 0) std::this_thread::yield();  // give the helper a chance now and then
    slot.Finish();
    ASSERT_EQ(runs[static_cast<size_t>(i)], 1) << "task " << i << " after Finish";
  }
  slot.Close();
  helper.join();  // Serve returned: the slot is closed
  EXPECT_EQ(slot.run_by_helper() + slot.run_by_owner(), kTasks);
}

TEST(HelpSlot, FinishWaitsForATaskTheHelperTook) {
  constexpr auto kDeadline = std::chrono::seconds(30);
  HelpSlot slot;
  slot.Open();
  std::thread helper([&] { slot.Serve(); });
  std::promise<void> started, release, finishing;
  std::shared_future<void> released = release.get_future().share();
  std::atomic<bool> done{false};
  const std::function<void()> task = [&] {
    started.set_value();
    released.wait_for(kDeadline);  // held until the owner is inside Finish
    done = true;
  };
  slot.Offer(&task);
  ASSERT_EQ(started.get_future().wait_for(kDeadline), std::future_status::ready)
      << "the helper never took the task";
  // Releases the task once the owner has gone into Finish (it may not have blocked yet: either
  // way Finish must not return before the task is done).
  std::thread releaser([&, entered = finishing.get_future()] {
    entered.wait_for(kDeadline);
    release.set_value();
  });
  finishing.set_value();
  slot.Finish();
  EXPECT_TRUE(done);
  releaser.join();
  EXPECT_EQ(slot.run_by_helper(), 1);
  EXPECT_EQ(slot.run_by_owner(), 0);
  slot.Close();
  helper.join();
}

TEST(HelpSlot, ServeReturnsOnAClosedSlotAndTheOwnerRunsItsTasksAlone) {
  HelpSlot slot;
  slot.Serve();  // never opened: returns at once
  slot.Open();
  slot.Close();
  slot.Serve();  // closed: returns at once
  int runs = 0;
  const std::function<void()> task = [&] { ++runs; };
  slot.Offer(&task);
  slot.Finish();
  EXPECT_EQ(runs, 1);
  EXPECT_EQ(slot.run_by_owner(), 1);
}

std::vector<float> Flat(const CoTrainer& t, AgentId a) {
  const torch::Tensor p = t.learner(a).flat_params().detach().contiguous();
  return std::vector<float>(p.data_ptr<float>(), p.data_ptr<float>() + p.numel());
}

// Trains `iterations` batches of one 8-copy fragment each and returns both agents' weights;
// *helped: the target's halves the observer's thread computed, *owned: those the target's own
// thread computed. With two threads the target's slot leaves every half to the helper (the
// observer's thread, once the observer is done), so that the bit-equality below is a test of
// halves computed elsewhere, not of a helper that happened to take none.
std::vector<float> TrainedWeights(Config cfg, int threads, int iterations, int64_t* helped,
                                  int64_t* owned = nullptr) {
  cfg.train.num_threads = threads;
  CoTrainer trainer(cfg);
  if (threads >= 2)
    trainer.learner(AgentId::kTarget).help_slot().set_leave_to_helper_for_testing(true);
  Sampler sampler(cfg, 8, 1);
  EXPECT_TRUE(sampler.init_status().ok());
  for (int it = 0; it < iterations; ++it) {
    EXPECT_TRUE(sampler.SetWeights(trainer.Weights()).ok());
    std::vector<Fragment> batch(1);
    sampler.Sample(&batch[0]);
    const TrainReport r = trainer.Train(batch);
    EXPECT_TRUE(r.status.ok()) << r.status.message();
  }
  std::vector<float> w = Flat(trainer, AgentId::kObserver);
  const std::vector<float> t = Flat(trainer, AgentId::kTarget);
  w.insert(w.end(), t.begin(), t.end());
  *helped = trainer.learner(AgentId::kTarget).help_slot().run_by_helper();
  if (owned != nullptr) *owned = trainer.learner(AgentId::kTarget).help_slot().run_by_owner();
  return w;
}

TEST(HelpSlot, OneOrTwoThreadsTrainTheSameWeightsBitForBit) {
  Config cfg = testing::SmallTrainingConfig(11, 64, 512);  // 8 copies x 64 steps: one batch
  cfg.model.hidden = {64, 64};
  cfg.model.vf_hidden = {64, 64};
  cfg.ppo.sgd_minibatch_size = 2 * AgentLearner::kMinHalfRows;  // minibatches that are halved
  cfg.ppo.target.num_sgd_iter = 6;  // the target trains longer: the observer's thread helps it
  int64_t helped_one = 0, owned_one = 0, helped_two = 0, owned_two = 0;
  const std::vector<float> one = TrainedWeights(cfg, 1, 3, &helped_one, &owned_one);
  const std::vector<float> two = TrainedWeights(cfg, 2, 3, &helped_two, &owned_two);
  EXPECT_EQ(helped_one, 0) << "one thread: nobody to help";
  EXPECT_GT(owned_one, 0) << "the minibatches are not halved: the test checks nothing";
  // Every half of the target's minibatches computed by the other thread, as many as one thread
  // computed itself.
  EXPECT_EQ(owned_two, 0);
  EXPECT_EQ(helped_two, owned_one);
  EXPECT_EQ(one, two) << "two threads (" << helped_two << " halves computed by the helper)";
  // A thread that only helps: the observer frozen, the target trained on two threads.
  Config frozen = cfg;
  frozen.frozen.observer = "p";
  int64_t h1 = 0, o1 = 0, h2 = 0, o2 = 0;
  EXPECT_EQ(TrainedWeights(frozen, 1, 3, &h1, &o1), TrainedWeights(frozen, 2, 3, &h2, &o2))
      << h2 << " halves computed by the helper";
  EXPECT_GT(o1, 0);
  EXPECT_EQ(o2, 0);
  EXPECT_EQ(h2, o1);
}

}  // namespace
}  // namespace cotrain
