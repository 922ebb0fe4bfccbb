#include "common/nn/compute_threads.h"

#include <ATen/Context.h>
#include <ATen/Parallel.h>
#include <dlfcn.h>
#include <malloc.h>

#include <algorithm>
#include <filesystem>

namespace cotrain {

namespace {

// OpenBLAS's own controls, looked up at run time: the library comes in through LibTorch (and may
// be absent from another BLAS build), so there is no header or link-time symbol to rely on.
using SetThreadsFn = void (*)(int);
using GetThreadsFn = int (*)();
using ShutdownFn = int (*)();

template <class Fn>
Fn Lookup(const char* name) {
  return reinterpret_cast<Fn>(::dlsym(RTLD_DEFAULT, name));
}

}  // namespace

void ConfigureComputeThreads(int intra_op_threads) {
  if (auto set = Lookup<SetThreadsFn>("openblas_set_num_threads")) set(1);
  // With one thread OpenBLAS never hands work to its pool again; stopping it joins the workers
  // that the library's constructor started, so the process holds only the threads it was given.
  if (auto shutdown = Lookup<ShutdownFn>("blas_thread_shutdown_")) shutdown();
  // Every minibatch allocates and frees tensors of a few hundred KiB. With glibc's defaults each
  // is a fresh mmap whose pages the kernel faults in and zeroes again, then gives back (measured:
  // ~1,600 page faults per iteration, a third of the update's time in system time); keeping freed
  // memory in the heap for reuse removes that. The heap then keeps up to the trim threshold.
  mallopt(M_MMAP_THRESHOLD, 32 << 20);
  mallopt(M_TRIM_THRESHOLD, 512 << 20);
  at::set_num_threads(std::max(1, intra_op_threads));
  try {
    at::set_num_interop_threads(1);
  } catch (const std::exception&) {
    // Fixed once the inter-op pool has been used; this process's earlier setting stays.
  }
  // RLlib's KL rule halves kl_coeff on every batch whose KL stays below kl_target / 2; after ~150
  // batches it is denormal and every op touching it runs ~10x slower (measured: an 800k-step run
  // slowed from 6000 to 3250 steps/s). Flushing denormals keeps the rule and the speed.
  at::globalContext().setFlushDenormal(true);
}

int LearnerIntraOpThreads(int num_threads) { return num_threads >= 2 ? num_threads / 2 : 1; }

ComputeThreadsInEffect CurrentComputeThreads() {
  ComputeThreadsInEffect r;
  if (auto get = Lookup<GetThreadsFn>("openblas_get_num_threads")) r.blas_threads = get();
  r.intra_op_threads = at::get_num_threads();
  return r;
}

int ProcessThreadCount() {
  std::error_code ec;
  int n = 0;
  for (auto it = std::filesystem::directory_iterator("/proc/self/task", ec);
       !ec && it != std::filesystem::directory_iterator(); it.increment(ec)) {
    ++n;
  }
  return ec ? -1 : n;
}

}  // namespace cotrain
