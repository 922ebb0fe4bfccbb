#include "common/env/ekf.h"

#include <gtest/gtest.h>

#include <Eigen/Cholesky>
#include <Eigen/LU>

#include "common/util/rng.h"

namespace cotrain {
namespace {

void ExpectMatNear(const Mat4& a, const Mat4& b, double tol) {
  for (int i = 0; i < 4; ++i)
    for (int j = 0; j < 4; ++j)
      EXPECT_NEAR(a(i, j), b(i, j), tol) << "at (" << i << "," << j << ")";
}

TEST(Ekf, PredictMatchesHandComputation) {
  Track t;
  t.x = Vec4(0.0, 0.0, 1.0, 2.0);
  t.P = Mat4::Identity();
  EkfPredict(t, 2.0, 2.0);
  EXPECT_DOUBLE_EQ(t.x(0), 2.0);
  EXPECT_DOUBLE_EQ(t.x(1), 4.0);
  EXPECT_DOUBLE_EQ(t.x(2), 1.0);
  EXPECT_DOUBLE_EQ(t.x(3), 2.0);
  // F I F^T = [[5,0,2,0],[0,5,0,2],[2,0,1,0],[0,2,0,1]]; Q(sigma=2, dt=2) has 16 everywhere it is
  // non-zero (4*16/4, 4*8/2, 4*4).
  Mat4 expected;
  expected << 21, 0, 18, 0,  //
      0, 21, 0, 18,          //
      18, 0, 17, 0,          //
      0, 18, 0, 17;
  ExpectMatNear(t.P, expected, 1e-12);
}

TEST(Ekf, ProcessNoiseClosedForm) {
  const Mat4 Q = ProcessNoise(2.0, 2.0);
  EXPECT_DOUBLE_EQ(Q(0, 0), 16.0);
  EXPECT_DOUBLE_EQ(Q(0, 2), 16.0);
  EXPECT_DOUBLE_EQ(Q(2, 2), 16.0);
  EXPECT_DOUBLE_EQ(Q(0, 1), 0.0);
  const Mat4 Q1 = ProcessNoise(1.0, 3.0);
  EXPECT_DOUBLE_EQ(Q1(1, 1), 9.0 / 4.0);
  EXPECT_DOUBLE_EQ(Q1(1, 3), 9.0 / 2.0);
  EXPECT_DOUBLE_EQ(Q1(3, 3), 9.0);
}

TEST(Ekf, UpdateMatchesHandComputation) {
  // Observer at the origin facing east; estimate 100 m ahead; P = diag(100, 100, 1, 1);
  // sigma_r = 10 m, sigma_b = 0.1 rad; z = (110 m, 0.01 rad).
  // H = [[1,0,0,0],[0,0.01,0,0]], S = diag(200, 0.02), K = [[0.5,0],[0,50],[0,0],[0,0]],
  // x = (105, 0.5, 0, 0), P = diag(25,25,1,1) + diag(25,25,0,0) = diag(50,50,1,1).
  Track t;
  t.x = Vec4(100.0, 0.0, 0.0, 0.0);
  t.P = Vec4(100.0, 100.0, 1.0, 1.0).asDiagonal();
  const Platform o{0.0, 0.0, 0.0, 0.0};
  ASSERT_TRUE(EkfUpdate(t, Vec2(110.0, 0.01), o, 10.0, 0.1));
  EXPECT_NEAR(t.x(0), 105.0, 1e-12);
  EXPECT_NEAR(t.x(1), 0.5, 1e-12);
  EXPECT_NEAR(t.x(2), 0.0, 1e-12);
  EXPECT_NEAR(t.x(3), 0.0, 1e-12);
  ExpectMatNear(t.P, Mat4(Vec4(50.0, 50.0, 1.0, 1.0).asDiagonal()), 1e-10);
}

TEST(Ekf, BearingResidualIsWrapped) {
  // Estimate straight behind (h bearing = pi); measured bearing -pi + 0.01 is 0.01 rad away, not
  // 2 pi - 0.01. Expected: py moves by K(1,1) * 0.01 = -50 * 0.01 = -0.5.
  Track t;
  t.x = Vec4(-100.0, 0.0, 0.0, 0.0);
  t.P = Vec4(100.0, 100.0, 1.0, 1.0).asDiagonal();
  const Platform o{0.0, 0.0, 0.0, 0.0};
  ASSERT_TRUE(EkfUpdate(t, Vec2(100.0, -kPi + 0.01), o, 10.0, 0.1));
  EXPECT_NEAR(t.x(0), -100.0, 1e-9);
  EXPECT_NEAR(t.x(1), -0.5, 1e-9);
}

TEST(Ekf, JacobianMatchesFiniteDifferences) {
  const Platform o{10.0, -20.0, 0.3, 0.0};
  const Vec4 x(500.0, 300.0, 3.0, -1.0);
  const Mat24 H = MeasurementJacobian(x, o);
  for (int j = 0; j < 4; ++j) {
    Vec4 dx = Vec4::Zero();
    dx(j) = 1e-4;
    const Vec2 fd = (MeasurementFunction(x + dx, o) - MeasurementFunction(x - dx, o)) / 2e-4;
    EXPECT_NEAR(H(0, j), fd(0), 1e-8);
    EXPECT_NEAR(H(1, j), fd(1), 1e-8);
  }
}

TEST(Ekf, UpdateRefusesDegenerateGeometry) {
  Track t;
  t.x = Vec4(1.0, 2.0, 0.0, 0.0);
  const Track before = t;
  EXPECT_FALSE(EkfUpdate(t, Vec2(5.0, 0.0), Platform{1.0, 2.0, 0.0, 0.0}, 40.0, 0.005));
  EXPECT_EQ(t.x, before.x);
}

TEST(Ekf, EntropyClosedForm) {
  // S = 0.5 ln det(2 pi e P); for P = I: 2 ln(2 pi e).
  EXPECT_NEAR(TrackEntropy(Mat4::Identity()), 2.0 * std::log(2.0 * kPi * std::exp(1.0)), 1e-12);
  const Mat4 P = Vec4(1e4, 1e4, 400.0, 400.0).asDiagonal();
  const double expected =
      0.5 * (4.0 * std::log(2.0 * kPi) + 4.0 + std::log(1e4 * 1e4 * 400.0 * 400.0));
  EXPECT_NEAR(TrackEntropy(P), expected, 1e-12);
  EXPECT_NEAR(TrackEntropy(P), 20.87, 0.01);
  // A correlated P: det computed by hand: [[2,1],[1,2]] blocks have det 3, so det P = 9.
  Mat4 C = Mat4::Zero();
  C << 2, 0, 1, 0, 0, 2, 0, 1, 1, 0, 2, 0, 0, 1, 0, 2;
  EXPECT_NEAR(TrackEntropy(C), 0.5 * (4.0 * std::log(2.0 * kPi * std::exp(1.0)) + std::log(9.0)),
              1e-12);
}

// Filter consistency: a target that moves exactly as the filter's model assumes (piecewise constant
// white acceleration), always measured. The normalised estimation error squared,
// NEES = e^T P^-1 e, averaged over N runs, should follow chi2(4 N) / N at every step.
TEST(Ekf, NeesIsConsistentWithChiSquareBounds) {
  const int kRuns = 200;
  const int kSteps = 40;
  const int kSkip = 3;  // transient of linearising at the poor initial estimate
  const double dt = 2.0, sigma_a = 2.0, sr = 40.0, sb = 0.005;
  Rng rng(12345);
  std::vector<double> nees_sum(kSteps, 0.0);
  const Platform o{0.0, 0.0, 0.0, 0.0};
  for (int run = 0; run < kRuns; ++run) {
    Vec4 truth(3000.0, 100.0, 5.0, -3.0);
    Track t;
    t.P = Vec4(100.0 * 100.0, 100.0 * 100.0, 20.0 * 20.0, 20.0 * 20.0).asDiagonal();
    t.x = truth + Vec4(100.0 * rng.Normal(), 100.0 * rng.Normal(), 20.0 * rng.Normal(),
                       20.0 * rng.Normal());
    for (int k = 0; k < kSteps; ++k) {
      const double ax = sigma_a * rng.Normal(), ay = sigma_a * rng.Normal();
      truth(0) += dt * truth(2) + 0.5 * dt * dt * ax;
      truth(1) += dt * truth(3) + 0.5 * dt * dt * ay;
      truth(2) += dt * ax;
      truth(3) += dt * ay;
      EkfPredict(t, dt, sigma_a);
      const Vec2 h = MeasurementFunction(truth, o);
      const Vec2 z(h(0) + sr * rng.Normal(), h(1) + sb * rng.Normal());
      ASSERT_TRUE(EkfUpdate(t, z, o, sr, sb));
      const Vec4 e = truth - t.x;
      nees_sum[k] += e.dot(t.P.ldlt().solve(e));
    }
  }
  // chi2(800)/200: mean 4, sd sqrt(2*800)/200 = 0.2. 99.9% two-sided about +-3.3 sd.
  int outside = 0;
  double grand = 0.0;
  for (int k = kSkip; k < kSteps; ++k) {
    const double mean = nees_sum[k] / kRuns;
    grand += mean / (kSteps - kSkip);
    if (mean < 4.0 - 3.3 * 0.2 || mean > 4.0 + 3.3 * 0.2) ++outside;
  }
  EXPECT_LE(outside, 2) << "steps with mean NEES outside the 99.9% chi-square interval";
  EXPECT_NEAR(grand, 4.0, 0.2);
}

TEST(Ekf, CovarianceStaysSymmetricPositiveDefinite) {
  Rng rng(7);
  Track t;
  t.x = Vec4(1000.0, 0.0, 0.0, 0.0);
  t.P = Vec4(1e4, 1e4, 400.0, 400.0).asDiagonal();
  Platform o{0.0, 0.0, 0.0, 0.0};
  for (int k = 0; k < 20000; ++k) {
    EkfPredict(t, 2.0, 2.0);
    if (rng.Uniform() < 0.7) {
      const Vec2 h = MeasurementFunction(t.x, o);
      EkfUpdate(t, Vec2(h(0) + 40.0 * rng.Normal(), h(1) + 0.005 * rng.Normal()), o, 40.0, 0.005);
    }
    o.phi = WrapAngle(o.phi + 0.01);
    ASSERT_LE((t.P - t.P.transpose()).cwiseAbs().maxCoeff(), 1e-9 * t.P.cwiseAbs().maxCoeff());
    Eigen::LLT<Mat4> llt(t.P);
    ASSERT_EQ(llt.info(), Eigen::Success) << "P not positive definite at step " << k;
    // Keep the estimate in a bounded region so the geometry stays sane.
    if (k % 100 == 99) t.x.head<2>() = Vec2(1000.0, 0.0);
  }
}

}  // namespace
}  // namespace cotrain
