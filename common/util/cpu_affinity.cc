#include "common/util/cpu_affinity.h"

#include <sched.h>

#include <cerrno>
#include <cstring>

namespace cotrain {

std::vector<int> AllowedCpus() {
  cpu_set_t set;
  CPU_ZERO(&set);
  std::vector<int> cpus;
  if (pthread_getaffinity_np(pthread_self(), sizeof(set), &set) != 0) return cpus;
  for (int c = 0; c < CPU_SETSIZE; ++c) {
    if (CPU_ISSET(c, &set)) cpus.push_back(c);
  }
  return cpus;
}

std::string FormatCpuList(const std::vector<int>& cpus) {
  std::string out;
  for (size_t i = 0; i < cpus.size();) {
    size_t j = i;
    while (j + 1 < cpus.size() && cpus[j + 1] == cpus[j] + 1) ++j;
    if (!out.empty()) out += ',';
    out += std::to_string(cpus[i]);
    if (j > i) out += '-' + std::to_string(cpus[j]);
    i = j + 1;
  }
  return out;
}

Status SetThreadCpus(pthread_t thread, const std::vector<int>& cpus) {
  if (cpus.empty()) return InvalidArgument("no CPU to run on");
  cpu_set_t set;
  CPU_ZERO(&set);
  for (int c : cpus) {
    if (c < 0 || c >= CPU_SETSIZE) {
      return InvalidArgument("CPU " + std::to_string(c) + " is outside 0.." +
                             std::to_string(CPU_SETSIZE - 1));
    }
    CPU_SET(c, &set);
  }
  // pthread_setaffinity_np returns the error number instead of setting errno.
  if (const int e = pthread_setaffinity_np(thread, sizeof(set), &set); e != 0) {
    return Internal("cannot run a thread on CPUs " + FormatCpuList(cpus) + ": " + std::strerror(e));
  }
  return OkStatus();
}

}  // namespace cotrain
