// Elementwise kernels of the networks' hot loops, vectorised with AVX2 + FMA when the CPU has them
// (checked once at run time; the build stays generic x86-64). LibTorch's tanh costs 2.2 ns per
// element on this machine, more than all matrix products of a 64x64 MLP's forward pass; this one
// costs a fraction of that.
#pragma once

#include <cstdint>

namespace cotrain {

// x[i] = tanh(x[i]) for i < n: the rational approximation Eigen uses for float
// (generic_fast_tanh_float), within a few units in the last place of std::tanh, saturating to
// +-1 beyond |x| = 7.9.
void TanhInPlace(float* x, int64_t n);

// dz[i] = dh[i] * (1 - h[i]^2): the gradient through tanh, given its output h. dz may alias dh.
void TanhBackward(const float* h, const float* dh, float* dz, int64_t n);

// One Adam step (torch::optim::Adam's update: betas b1, b2, bias-corrected, no weight decay) over
// n parameters in place: m = b1 m + (1 - b1) g, v = b2 v + (1 - b2) g^2,
// p -= step * m / (sqrt(v) * inv_sqrt_bc2 + eps), with step = lr / (1 - b1^t) and
// inv_sqrt_bc2 = 1 / sqrt(1 - b2^t).
void AdamStep(float* p, float* m, float* v, const float* g, int64_t n, float b1, float b2,
              float step, float inv_sqrt_bc2, float eps);

// sum g[i]^2 in double: the squares added into eight lanes, lane i % 8 (a tail after the last
// whole eight into lane 0), then the lanes in order. Eight independent sums: one running sum is a
// chain of dependent adds (4 cycles each), which made this 40% of UpdateMinibatch at 256x256.
double SquaredNorm(const float* g, int64_t n);

// g[i] *= scale (in float), then SquaredNorm of the result, in one pass: the same bits as a
// scaling pass and then SquaredNorm.
double ScaleAndSquaredNorm(float* g, int64_t n, float scale);

// AdamStep on the gradient g[i] * grad_scale (in float; g itself is not written), returning that
// gradient's SquaredNorm, bit for bit, from the same pass (for a step that needs no gradient
// clipping, so that the norm is only reported). With grad_scale the bits of ScaleAndSquaredNorm
// and then AdamStep, without their second pass over g (the learner ranks' mean, 1/N of the sum).
double AdamStepAndSquaredNorm(float* p, float* m, float* v, const float* g, int64_t n, float b1,
                              float b2, float step, float inv_sqrt_bc2, float eps,
                              float grad_scale = 1.0f);

// out[c] = sum over r < rows of a[r * ld + c], for c < cols: each column summed in row order from
// 0.0f, so the result is bit for bit the plain double loop's (AVX2 keeps 64 columns' sums in
// registers instead of storing and reloading the row of sums for every row).
void ColumnSums(const float* a, int64_t rows, int64_t cols, int64_t ld, float* out);

// How many of x[0..n) have |x| > threshold.
int64_t CountAbsAbove(const float* x, int64_t n, float threshold);

// True when the AVX2 + FMA kernels are in use.
bool FastMathVectorised();

}  // namespace cotrain
