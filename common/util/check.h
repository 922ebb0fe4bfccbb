// Checks for broken invariants (programming errors, never bad input). On failure they print the
// expression, both operands and the location, then abort. Bad input is reported with Status
// instead.
#pragma once

#include <cstdlib>
#include <iostream>
#include <sstream>

namespace cotrain::internal {

[[noreturn]] inline void CheckFail(const char* file, int line, const std::string& what) {
  std::cerr << file << ":" << line << ": check failed: " << what << std::endl;
  std::abort();
}

template <class A, class B>
std::string CheckOpMessage(const char* expr, const A& a, const B& b) {
  std::ostringstream os;
  os << expr << " (" << a << " vs " << b << ")";
  return os.str();
}

}  // namespace cotrain::internal

#define COTRAIN_CHECK(cond) \
  ((cond) ? (void)0 : ::cotrain::internal::CheckFail(__FILE__, __LINE__, #cond))

#define COTRAIN_CHECK_OP(op, a, b)              \
  (((a)op(b)) ? (void)0                         \
              : ::cotrain::internal::CheckFail( \
                    __FILE__, __LINE__,         \
                    ::cotrain::internal::CheckOpMessage(#a " " #op " " #b, (a), (b))))

#define COTRAIN_CHECK_EQ(a, b) COTRAIN_CHECK_OP(==, a, b)
#define COTRAIN_CHECK_NE(a, b) COTRAIN_CHECK_OP(!=, a, b)
#define COTRAIN_CHECK_LT(a, b) COTRAIN_CHECK_OP(<, a, b)
#define COTRAIN_CHECK_LE(a, b) COTRAIN_CHECK_OP(<=, a, b)
#define COTRAIN_CHECK_GT(a, b) COTRAIN_CHECK_OP(>, a, b)
#define COTRAIN_CHECK_GE(a, b) COTRAIN_CHECK_OP(>=, a, b)
