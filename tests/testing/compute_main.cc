// GoogleTest main of the test binaries that run LibTorch: the compute threads are set once, as
// every main() of the project does (common/nn/compute_threads.h), before any test starts one.
#include <gtest/gtest.h>

#include "common/nn/compute_threads.h"

int main(int argc, char** argv) {
  cotrain::ConfigureComputeThreads(1);
  testing::InitGoogleTest(&argc, argv);
  return RUN_ALL_TESTS();
}
