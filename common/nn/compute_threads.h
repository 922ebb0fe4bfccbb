// The compute threads of a process. Debian's LibTorch runs its matrix products in OpenBLAS's
// pthread build, which starts its own pool of (cores - 1) worker threads when the library loads
// and is not governed by at::set_num_threads; beside LibTorch's OpenMP intra-op pool and our own
// agent threads it oversubscribes the cores, and its workers spin (measured: 34 s of system time
// in a 56 s training run). Every main() calls ConfigureComputeThreads once, before it starts any
// thread of its own.
#pragma once

namespace cotrain {

// Sets OpenBLAS to one thread (matrix products run on the calling thread) and stops its worker
// threads, LibTorch's intra-op (OpenMP) pool to `intra_op_threads` per calling thread, its
// inter-op pool to 1 (where not fixed yet), and flushes denormals to zero on the calling thread
// (threads it starts later inherit the floating-point mode), and keeps freed memory of up to 32 MiB
// per block in the heap (glibc mallopt) instead of returning it to the kernel after every
// minibatch. Idempotent. intra_op_threads >= 1.
void ConfigureComputeThreads(int intra_op_threads);

// The intra-op threads of each agent's update in a learner whose budget is `num_threads`
// (train.num_threads): with 2 or more the two agents train on their own threads, each with half of
// the budget; with 1 they train one after the other on one thread.
int LearnerIntraOpThreads(int num_threads);

// What is in effect: OpenBLAS's thread count (-1 when the process has no OpenBLAS) and
// LibTorch's intra-op threads of the calling thread.
struct ComputeThreadsInEffect {
  int blas_threads = -1;
  int intra_op_threads = 0;
};
ComputeThreadsInEffect CurrentComputeThreads();

// Threads of this process now (entries of /proc/self/task), -1 if unreadable.
int ProcessThreadCount();

}  // namespace cotrain
