// The last line of defence of every main(): an exception that no code turned into a status still
// ends the process with one line naming it and exit 1, never std::terminate's abort.
#pragma once

#include <cstdio>
#include <exception>

namespace cotrain {

// Returns body(argc, argv), or 1 after "<name>: internal error: <what>" on stderr.
inline int GuardedMain(const char* name, int (*body)(int, char**), int argc, char** argv) {
  try {
    return body(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: internal error: %s\n", name, e.what());
  } catch (...) {
    std::fprintf(stderr, "%s: internal error (unknown exception)\n", name);
  }
  return 1;
}

}  // namespace cotrain
