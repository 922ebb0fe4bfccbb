// A small, fast, portable random number generator (xoshiro256**, seeded through splitmix64) with
// uniform and normal draws. Portable so that the same seed gives the same numbers with any standard
// library; cheap to copy so that every environment copy and every policy stream owns one.
#pragma once

#include <cmath>
#include <cstdint>
#include <numbers>

namespace cotrain {

inline uint64_t SplitMix64(uint64_t& x) {
  uint64_t z = (x += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

class Rng {
 public:
  explicit Rng(uint64_t seed = 0) { Seed(seed); }

  void Seed(uint64_t seed) {
    uint64_t x = seed;
    for (auto& w : s_) w = SplitMix64(x);
    has_spare_ = false;
  }

  uint64_t NextU64() {
    const uint64_t result = Rotl(s_[1] * 5, 7) * 9;
    const uint64_t t = s_[1] << 17;
    s_[2] ^= s_[0];
    s_[3] ^= s_[1];
    s_[1] ^= s_[2];
    s_[0] ^= s_[3];
    s_[2] ^= t;
    s_[3] = Rotl(s_[3], 45);
    return result;
  }

  // Uniform in [0, 1), 53 random bits.
  double Uniform() { return static_cast<double>(NextU64() >> 11) * 0x1.0p-53; }
  // Uniform in [lo, hi).
  double Uniform(double lo, double hi) { return lo + (hi - lo) * Uniform(); }
  // Uniform in (-pi, pi].
  double UniformAngle() { return std::numbers::pi - 2.0 * std::numbers::pi * Uniform(); }

  // Standard normal by Box-Muller; the second value of each pair is kept for the next call.
  double Normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u1 = Uniform();
    while (u1 <= 0.0) u1 = Uniform();
    const double u2 = Uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    const double a = 2.0 * std::numbers::pi * u2;
    spare_ = r * std::sin(a);
    has_spare_ = true;
    return r * std::cos(a);
  }

 private:
  static uint64_t Rotl(uint64_t x, int k) { return (x << k) | (x >> (64 - k)); }
  uint64_t s_[4];
  double spare_ = 0.0;
  bool has_spare_ = false;
};

// The stream ids of StreamSeed, one per purpose. The values are part of every run's determinism
// (a changed id changes every trained policy): add new ones, never renumber.
enum RandomStream : uint64_t {
  kStreamObserverPolicy = 1,         // per env copy: the observer policy's sampling noise
  kStreamTargetPolicy = 2,           // per env copy: the target policy's sampling noise
  kStreamTrainerObserverBatch = 77,  // CoTrainer: the observer's minibatch shuffles
  kStreamTrainerTargetBatch = 78,    // CoTrainer: the target's minibatch shuffles
  kStreamOpponentPool = 555,         // CoTrainer: the opponent pool's choices
  kStreamSamplerInitWeights = 991,   // Sampler: initial weights before the first SetWeights
  kStreamSamplerPool = 4243,         // Sampler: what each episode of a copy plays
};

// Derives an independent stream seed from a base seed and a stream id (a RandomStream).
inline uint64_t StreamSeed(uint64_t seed, uint64_t stream) {
  uint64_t x = seed ^ (0xd1b54a32d192ed03ULL * (stream + 1));
  return SplitMix64(x);
}

}  // namespace cotrain
