// Field visitors: each config struct lists its fields once, in a VisitFields(struct, visitor)
// function, and that list serves loading (with range checks and unknown-key errors), dumping to
// YAML and comparison. A field carries its key, a pointer to the value, an allowed range and a help
// text.
#pragma once

#include <cstdint>
#include <limits>
#include <string>
#include <vector>

namespace cotrain {

// Closed or open numeric bounds for a field. Strings and bools ignore them.
struct Bounds {
  double lo = -std::numeric_limits<double>::infinity();
  double hi = std::numeric_limits<double>::infinity();
  bool lo_open = false;
  bool hi_open = false;

  static Bounds Any() { return {}; }
  static Bounds Positive() { return {0.0, std::numeric_limits<double>::infinity(), true, false}; }
  static Bounds NonNegative() {
    return {0.0, std::numeric_limits<double>::infinity(), false, false};
  }
  static Bounds Closed(double lo, double hi) { return {lo, hi, false, false}; }
  static Bounds LeftOpen(double lo, double hi) { return {lo, hi, true, false}; }
  static Bounds Open(double lo, double hi) { return {lo, hi, true, true}; }
  static Bounds AtLeast(double lo) {
    return {lo, std::numeric_limits<double>::infinity(), false, false};
  }

  bool Contains(double v) const {
    if (!(v == v)) return false;  // NaN
    if (lo_open ? !(v > lo) : !(v >= lo)) return false;
    if (hi_open ? !(v < hi) : !(v <= hi)) return false;
    return true;
  }
  std::string Describe() const;  // "[1, inf]"
  std::string InWords() const;   // "at least 1", "above 0 and at most 1", "between 0 and 1"
};

}  // namespace cotrain
