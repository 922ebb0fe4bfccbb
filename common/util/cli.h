// Command-line helpers shared by the three binaries: checks whose messages say in plain words what
// a flag accepts, and the one format of every error: "PROGRAM: error: WHAT" on one line of stderr
// (PROGRAM is "cotrain-learner", "cotrain-actor", or "cotrain SUB" for a sub-command).
#pragma once

#include <CLI/CLI.hpp>
#include <cstdio>
#include <string>
#include <vector>

#include "common/util/main_guard.h"

namespace cotrain {

inline std::string FormatFlagNumber(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.10g", v);
  return buf;
}

// A number >= lo: "must be at least LO, got X" (CLI11 prefixes the flag's name).
inline CLI::Validator AtLeast(double lo) {
  return CLI::Validator(
      [lo](std::string& text) -> std::string {
        double v = 0.0;
        if (!CLI::detail::lexical_cast(text, v) || !(v >= lo)) {
          return "must be at least " + FormatFlagNumber(lo) + ", got " + text;
        }
        return "";
      },
      ">= " + FormatFlagNumber(lo), "AtLeast");
}

// A number > lo: "must be above LO, got X".
inline CLI::Validator Above(double lo) {
  return CLI::Validator(
      [lo](std::string& text) -> std::string {
        double v = 0.0;
        if (!CLI::detail::lexical_cast(text, v) || !(v > lo)) {
          return "must be above " + FormatFlagNumber(lo) + ", got " + text;
        }
        return "";
      },
      "> " + FormatFlagNumber(lo), "Above");
}

// A whole number 0 or more written as digits: an unsigned flag must not take "-1" as 2^64 - 1.
inline CLI::Validator WholeNumber() {
  return CLI::Validator(
      [](std::string& text) -> std::string {
        if (text.empty() || text.find_first_not_of("0123456789") != std::string::npos) {
          return "must be a whole number 0 or more, got " + text;
        }
        return "";
      },
      "UINT", "WholeNumber");
}

// Parses the command line. Returns -1 when the program is to go on, else the exit code: 0 after
// --help, 2 after a parse error (one line, "PROGRAM: error: ... (see PROGRAM --help)"). A word
// where a sub-command is required that names none is "unknown subcommand 'X' (valid: ...)".
inline int ParseCommandLine(CLI::App& app, int argc, char** argv, const std::string& program) {
  std::string name = program;
  CLI::App* current = &app;
  for (int i = 1; i < argc && current->get_require_subcommand_min() > 0; ++i) {
    const std::string word = argv[i];
    if (word.empty() || word[0] == '-') break;
    std::vector<std::string> valid;
    CLI::App* next = nullptr;
    for (CLI::App* sub : current->get_subcommands([](CLI::App*) { return true; })) {
      valid.push_back(sub->get_name());
      if (sub->check_name(word)) next = sub;
    }
    if (next == nullptr) {
      std::string list;
      for (const std::string& v : valid) list += (list.empty() ? "" : ", ") + v;
      return ErrorExit(name, "unknown subcommand '" + word + "' (valid: " + list + ")");
    }
    name += " " + next->get_name();
    current = next;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    if (e.get_exit_code() == 0) return app.exit(e);  // --help
    std::string what = e.what();
    if (what.rfind("A subcommand is required", 0) == 0) {
      std::string list;
      for (CLI::App* sub : current->get_subcommands([](CLI::App*) { return true; })) {
        list += (list.empty() ? "" : ", ") + sub->get_name();
      }
      return ErrorExit(name, "a subcommand is required (valid: " + list + ")");
    }
    return ErrorExit(name, what + " (see " + name + " --help)");
  }
  return -1;
}

}  // namespace cotrain
