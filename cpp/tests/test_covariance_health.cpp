// Covariance repair (docs/algorithm.md §8b): healthy matrices are left alone, indefinite ones
// become positive semidefinite with their variances kept, on states of very different scales.
#include <doctest/doctest.h>

#include <Eigen/Eigenvalues>

#include "insfusion/covariance_health.hpp"

using namespace insfusion;
using Mat4 = Eigen::Matrix4d;

namespace {

// A covariance with scales from 25 m^2 down to 1e-10 (rad/s)^2 and correlation matrix C.
Mat4 scaled(const Mat4& C) {
  const Eigen::Vector4d sd(5.0, 0.3, 1e-3, 1e-5);
  return sd.asDiagonal() * C * sd.asDiagonal();
}

double min_correlation_eigenvalue(const Mat4& P) {
  const Eigen::Vector4d inv = P.diagonal().cwiseSqrt().cwiseInverse();
  return Eigen::SelfAdjointEigenSolver<Mat4>(inv.asDiagonal() * P * inv.asDiagonal()).eigenvalues().minCoeff();
}

}  // namespace

TEST_CASE("a positive definite covariance is not touched") {
  Mat4 C = Mat4::Identity();
  C(0, 1) = C(1, 0) = 0.9;
  C(2, 3) = C(3, 2) = -0.99;
  Mat4 P = scaled(C);
  const Mat4 before = P;
  CHECK_FALSE(repair_covariance(P));
  CHECK(P == before);
}

TEST_CASE("a semidefinite covariance (a state known exactly) is kept") {
  Mat4 P = scaled(Mat4::Identity());
  P.row(2).setZero();
  P.col(2).setZero();
  const Mat4 before = P;
  CHECK_FALSE(repair_covariance(P));
  CHECK(P == before);
}

TEST_CASE("an indefinite covariance is repaired to semidefinite, variances nearly kept") {
  Mat4 C = Mat4::Identity();
  C(0, 3) = C(3, 0) = 1.02;  // |correlation| > 1: indefinite, on the largest and smallest scale
  Mat4 P = scaled(C);
  REQUIRE(min_correlation_eigenvalue(P) < -0.01);
  CHECK(repair_covariance(P));
  CHECK(min_correlation_eigenvalue(P) > -1e-12);
  CHECK((P - P.transpose()).norm() == 0.0);
  const Mat4 before = scaled(C);
  for (int i = 0; i < 4; ++i) CHECK(P(i, i) == doctest::Approx(before(i, i)).epsilon(0.02));
  CHECK(P(1, 1) == doctest::Approx(before(1, 1)).epsilon(1e-12));  // an uncorrelated state unchanged
}

TEST_CASE("a negative variance is replaced by its magnitude with its correlations dropped") {
  Mat4 C = Mat4::Identity();
  C(0, 1) = C(1, 0) = 0.5;
  C(1, 2) = C(2, 1) = 0.3;
  Mat4 P = scaled(C);
  P(1, 1) = -P(1, 1);
  CHECK(repair_covariance(P));
  CHECK(P(1, 1) == doctest::Approx(0.09));
  CHECK(P(0, 1) == 0.0);
  CHECK(P(1, 2) == 0.0);
  CHECK(min_correlation_eigenvalue(P) > -1e-12);
}
