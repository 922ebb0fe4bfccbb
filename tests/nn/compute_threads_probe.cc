// compute_threads_probe configured|default: one PPO update of both agents on two agent threads
// (train.num_threads 2), then prints "threads T blas B intra I user_s U system_s S" for
// compute_threads_test. With "configured" the process first calls ConfigureComputeThreads as every
// main() does; with "default" it leaves OpenBLAS and LibTorch as they load, which is what the test
// must be able to tell apart.
#include <sys/resource.h>

#include <cstdio>
#include <cstring>

#include "actor/sampler.h"
#include "common/nn/compute_threads.h"
#include "learner/co_trainer.h"

int main(int argc, char** argv) {
  if (argc != 2 ||
      (std::strcmp(argv[1], "configured") != 0 && std::strcmp(argv[1], "default") != 0)) {
    std::fprintf(stderr, "usage: compute_threads_probe configured|default\n");
    return 2;
  }
  cotrain::Config cfg;
  cfg.train.num_threads = 2;
  cfg.train.num_envs = 32;
  cfg.train.fragment_length = 64;
  cfg.ppo.sgd_minibatch_size = 256;
  cfg.ppo.num_sgd_iter = 4;
  if (std::strcmp(argv[1], "configured") == 0) {
    cotrain::ConfigureComputeThreads(cotrain::LearnerIntraOpThreads(cfg.train.num_threads));
  }
  cotrain::Sampler sampler(cfg, cfg.train.num_envs, /*seed=*/1);
  std::vector<cotrain::Fragment> batch(2);
  for (auto& f : batch) sampler.Sample(&f);
  cotrain::CoTrainer trainer(cfg);
  for (int i = 0; i < 3; ++i) trainer.Train(batch);
  const cotrain::ComputeThreadsInEffect now = cotrain::CurrentComputeThreads();
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  std::printf("threads %d blas %d intra %d user_s %.3f system_s %.3f\n",
              cotrain::ProcessThreadCount(), now.blas_threads, now.intra_op_threads,
              u.ru_utime.tv_sec + u.ru_utime.tv_usec * 1e-6,
              u.ru_stime.tv_sec + u.ru_stime.tv_usec * 1e-6);
  return 0;
}
