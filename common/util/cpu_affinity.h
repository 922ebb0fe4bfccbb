// The CPUs a thread may run on (Linux affinity), for processes that share a machine's cores:
// learner ranks on one host keep their update threads on CPUs of their own
// (cotrain-learner --rank-cpu, docs/cluster.md, "Ranks on one host").
#pragma once

#include <pthread.h>

#include <string>
#include <vector>

#include "common/util/status.h"

namespace cotrain {

// The CPUs the calling thread may run on, ascending (sched_getaffinity); empty if that failed.
std::vector<int> AllowedCpus();

// "0-3,6" for {0, 1, 2, 3, 6}; `cpus` ascending.
std::string FormatCpuList(const std::vector<int>& cpus);

// Restricts `thread` to `cpus` (non-empty, each in [0, CPU_SETSIZE)). InvalidArgument for a CPU
// outside that range, Internal with the system's reason when the kernel refuses (e.g. a CPU this
// process may not use).
Status SetThreadCpus(pthread_t thread, const std::vector<int>& cpus);

}  // namespace cotrain
