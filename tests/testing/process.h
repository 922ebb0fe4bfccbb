// Shared by every test that runs the binaries (COTRAIN_BIN) as child processes: spawn with a log
// file, wait for a condition or an exit with a deadline (never a fixed sleep), the learner's port
// from its --port-file (no probing for a free port), read logs, CSV and /proc.
#pragma once

#include <fcntl.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

extern char** environ;

namespace cotrain::testproc {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

inline fs::path TempDir(const std::string& name) {
  fs::path p = fs::temp_directory_path() / ("cotrain_" + name + "_" + std::to_string(getpid()));
  fs::remove_all(p);
  fs::create_directories(p);
  return p;
}

inline std::string Bin(const std::string& name) {
  const char* b = std::getenv("COTRAIN_BIN");
  return (fs::path(b ? b : "build/bin") / name).string();
}

// True as soon as `done()` holds, false if it still does not after `seconds` (polled every 10 ms).
inline bool WaitUntil(const std::function<bool()>& done, double seconds) {
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  while (!done()) {
    if (Clock::now() >= end) return false;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  return true;
}

// Starts `args` (args[0] a path) with stdout and stderr appended to `log`, in this process's
// environment without COTRAIN_TOKEN (a token of the user's shell must not leak into a test) plus
// `extra_env` ("NAME=value"). -1 on failure.
inline pid_t Spawn(const std::vector<std::string>& args, const fs::path& log,
                   const std::vector<std::string>& extra_env = {}) {
  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  std::vector<char*> envp;
  for (char** e = environ; *e; ++e) {
    if (std::string(*e).rfind("COTRAIN_TOKEN=", 0) != 0) envp.push_back(*e);
  }
  for (const auto& e : extra_env) envp.push_back(const_cast<char*>(e.c_str()));
  envp.push_back(nullptr);
  pid_t pid = -1;
  const int rc = posix_spawn(&pid, argv[0], &fa, nullptr, argv.data(), envp.data());
  posix_spawn_file_actions_destroy(&fa);
  return rc == 0 ? pid : -1;
}

// True when child `pid` has exited (a zombie, not yet reaped: WaitFor still gets its status).
inline bool Exited(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/stat");
  std::string stat;
  if (!std::getline(in, stat)) return true;
  const size_t paren = stat.rfind(')');
  return paren == std::string::npos || paren + 2 >= stat.size() || stat[paren + 2] == 'Z';
}

// The port a learner started with `--listen 127.0.0.1:0 --port-file FILE` bound, once FILE
// exists (it is written atomically); -1 if it does not within `seconds` or `pid` exits first.
inline int LearnerPort(const fs::path& port_file, pid_t pid, double seconds) {
  int port = -1;
  WaitUntil(
      [&] {
        std::ifstream in(port_file);
        if (in >> port && port > 0) return true;
        port = -1;
        return pid > 0 && Exited(pid);  // exited without a port: give up
      },
      seconds);
  return port;
}

// Exit code of a finished child, 128 + signal if it was killed; -1 if it still runs.
inline int Poll(pid_t pid) {
  int status = 0;
  if (waitpid(pid, &status, WNOHANG) != pid) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

// Waits for `pid` up to `seconds`; kills it (SIGKILL) after that. Returns the exit code, or 128 +
// signal, or -1 on timeout.
inline int WaitFor(pid_t pid, double seconds) {
  const auto end = Clock::now() + std::chrono::duration<double>(seconds);
  while (Clock::now() < end) {
    const int rc = Poll(pid);
    if (rc != -1) return rc;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  int status = 0;
  kill(pid, SIGKILL);
  waitpid(pid, &status, 0);
  return -1;
}

inline std::string Slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

inline size_t Count(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

inline std::vector<std::vector<std::string>> ReadCsv(const fs::path& p) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream in(p);
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string cell;
    while (std::getline(ss, cell, ',')) cells.push_back(cell);
    rows.push_back(cells);
  }
  return rows;
}

inline int Column(const std::vector<std::string>& header, const std::string& name) {
  for (size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return static_cast<int>(i);
  return -1;
}

// A "Vm...:" line of /proc/PID/status in KiB, -1 when unreadable (the process is gone).
inline long long ProcStatusKb(pid_t pid, const std::string& key) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key + ":", 0) == 0) return std::atoll(line.c_str() + key.size() + 1);
  }
  return -1;
}

}  // namespace cotrain::testproc
