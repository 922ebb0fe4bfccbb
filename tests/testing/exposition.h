// Reading a Prometheus text exposition in tests.
#pragma once

#include <cmath>
#include <cstdlib>
#include <sstream>
#include <string>

namespace cotrain::testing {

// The value of the series `name_and_labels` (`x_total`, `x{agent="observer"}`) in an exposition;
// NaN when absent.
inline double SeriesValue(const std::string& text, const std::string& name_and_labels) {
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);) {
    if (line.rfind(name_and_labels + " ", 0) == 0) {
      return std::strtod(line.c_str() + name_and_labels.size() + 1, nullptr);
    }
  }
  return std::nan("");
}

}  // namespace cotrain::testing
