cmake_minimum_required(VERSION 3.22)
project(cotrain VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

option(COTRAIN_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(COTRAIN_FUZZ "Instrument for libFuzzer (clang; scripts/fuzz.sh)" OFF)

# Warnings apply to our own code only; dependencies come in as SYSTEM includes.
add_library(cotrain_warnings INTERFACE)
# -Wno-stringop-overflow -Wno-array-bounds -Wno-restrict: GCC 12 false positives inside libstdc++'s char_traits (std::string copies
# inlined at -O2/-O3, GCC bug 105651), not a finding in our code.
target_compile_options(cotrain_warnings INTERFACE -Wall -Wextra
                       $<$<CXX_COMPILER_ID:GNU>:-Wno-stringop-overflow -Wno-array-bounds -Wno-restrict>)
if(COTRAIN_FUZZ)
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
elseif(COTRAIN_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(Eigen3 REQUIRED NO_MODULE)
find_package(yaml-cpp REQUIRED)
find_package(spdlog REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(GTest REQUIRED)
find_package(Threads REQUIRED)
find_package(Torch REQUIRED)
find_package(Gloo CONFIG REQUIRED)  # learner ranks (learner/gloo_group.h); libgloo-dev
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_package(prometheus-cpp CONFIG REQUIRED)  # metrics (common/util/metrics_exporter.h); prometheus-cpp-dev

enable_testing()
include(GoogleTest)

add_subdirectory(common)
add_subdirectory(proto)
add_subdirectory(learner)
add_subdirectory(actor)
add_subdirectory(tools)
add_subdirectory(examples)
add_subdirectory(tests)
