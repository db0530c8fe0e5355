// The sequential Joseph update against the textbook vector update, and the trapezoidal Qd.
#include <doctest/doctest.h>

#include <Eigen/Dense>
#include <unsupported/Eigen/MatrixFunctions>

#include "insfusion/error_model.hpp"
#include "insfusion/kalman.hpp"
#include "layout15.hpp"

using namespace insfusion;

namespace {
StateMat random_covariance(int seed) {
  std::srand(seed);
  const StateMat A = StateMat::Random();
  return A * A.transpose() + 0.1 * StateMat::Identity();
}
}  // namespace

TEST_CASE("sequential scalar Joseph updates equal the vector Joseph update for diagonal R") {
  const StateMat P0 = random_covariance(3);
  MeasurementBlock<3, kNumStates> m;
  std::srand(7);
  m.H = Eigen::Matrix<double, 3, kNumStates>::Random();
  m.z = Vec3(0.3, -1.2, 0.8);
  m.r = Vec3(0.5, 2.0, 0.1);
  // Textbook: K = P H^T S^-1, x = K z, P = (I - K H) P (I - K H)^T + K R K^T.
  const Mat3 S = m.H * P0 * m.H.transpose() + Mat3(m.r.asDiagonal());
  const Eigen::Matrix<double, kNumStates, 3> K = P0 * m.H.transpose() * S.inverse();
  const StateVec x_ref = K * m.z;
  const StateMat IKH = StateMat::Identity() - K * m.H;
  const StateMat P_ref = IKH * P0 * IKH.transpose() + K * m.r.asDiagonal() * K.transpose();

  StateVec x = StateVec::Zero();
  StateMat P = P0;
  const InnovationStats<3> st = innovation_stats(P, m);
  kalman_update(x, P, m);
  CHECK((x - x_ref).norm() < 1e-12 * x_ref.norm());
  CHECK((P - P_ref).norm() < 1e-12 * P_ref.norm());
  CHECK((P - P.transpose()).norm() == 0.0);
  CHECK(st.nis == doctest::Approx(m.z.dot(S.inverse() * m.z)).epsilon(1e-12));
}

TEST_CASE("innovation statistics through H's nonzero columns equal the dense H P H^T + R") {
  // A magnetometer-like H: two 3-column blocks, a column nonzero in one row only, the rest zero.
  const StateMat P0 = random_covariance(5);
  MeasurementBlock<3, kNumStates> m;
  std::srand(17);
  m.H.setZero();
  m.H.middleCols<3>(kAtt) = Mat3::Random();
  m.H.middleCols<3>(kAccelBias) = -Mat3::Identity();
  m.H(1, kVel + 2) = 0.7;
  m.z = Vec3(0.2, -0.6, 1.1);
  m.r = Vec3(0.4, 0.9, 0.2);
  const Mat3 S = m.H * P0 * m.H.transpose() + Mat3(m.r.asDiagonal());
  const InnovationStats<3> st = innovation_stats(P0, m);
  CHECK((st.s_diag - S.diagonal()).norm() < 1e-13 * S.norm());
  CHECK(st.nis == doctest::Approx(m.z.dot(S.inverse() * m.z)).epsilon(1e-12));
}

TEST_CASE("with a gain mask, the rank-2 update equals the Joseph form applied row by row") {
  // K masked is not the optimal gain, so P - a a^T / s would be wrong: the Joseph form must hold
  // for any K, and the expansion the update uses must too.
  const StateMat P0 = random_covariance(11);
  MeasurementBlock<3, kNumStates> m;
  std::srand(13);
  m.H = Eigen::Matrix<double, 3, kNumStates>::Random();
  m.z = Vec3(-0.4, 0.9, 0.2);
  m.r = Vec3(0.3, 1.5, 0.05);
  StateVec mask = StateVec::Ones();
  mask.segment<2>(kAtt).setZero();
  StateVec x_ref = StateVec::Zero();
  StateMat P_ref = P0;
  for (int i = 0; i < 3; ++i) {
    const Eigen::Matrix<double, 1, kNumStates> h = m.H.row(i);
    StateVec K = P_ref * h.transpose() / (h * P_ref * h.transpose() + m.r(i));
    K = K.cwiseProduct(mask);
    x_ref += K * (m.z(i) - h.dot(x_ref));
    const StateMat IKh = StateMat::Identity() - K * h;
    P_ref = (IKh * P_ref * IKh.transpose() + m.r(i) * K * K.transpose()).eval();
  }
  StateVec x = StateVec::Zero();
  StateMat P = P0;
  kalman_update(x, P, m, &mask);
  CHECK((x - x_ref).norm() < 1e-12 * x_ref.norm());
  CHECK((P - P_ref).norm() < 1e-12 * P_ref.norm());
  CHECK((P - P.transpose()).norm() == 0.0);
  CHECK(x.segment<2>(kAtt).norm() == 0.0);
}

TEST_CASE("the Joseph form keeps P positive definite for a near-perfect measurement") {
  StateMat P = random_covariance(5) * 1e4;
  MeasurementBlock<3, kNumStates> m;
  m.H.setZero();
  m.H.block<3, 3>(0, 0) = Mat3::Identity();
  m.z = Vec3(1.0, 2.0, 3.0);
  m.r = Vec3::Constant(1e-10);
  StateVec x = StateVec::Zero();
  kalman_update(x, P, m);
  const Eigen::SelfAdjointEigenSolver<StateMat> eig(P);
  CHECK(eig.eigenvalues().minCoeff() > 0.0);
  CHECK(P.block<3, 3>(0, 0).diagonal().maxCoeff() < 1e-9);
}

TEST_CASE("trapezoidal Qd is close to the exact Van Loan discretization at 100 Hz") {
  StateMat F = StateMat::Zero();
  F.block<3, 3>(kPos, kVel) = Mat3::Identity();
  F.block<3, 3>(kVel, kAtt) = skew(Vec3(0.2, -0.1, -9.8));
  F.block<3, 3>(kVel, kAccelBias) = Mat3::Identity();
  F.block<3, 3>(kAtt, kGyroBias) = -Mat3::Identity();
  F.block<3, 3>(kAtt, kAtt) = -skew(Vec3(5e-5, 0.0, -5e-5));
  F.block<3, 3>(kGyroBias, kGyroBias) = -Mat3::Identity() / 3600.0;
  F.block<3, 3>(kAccelBias, kAccelBias) = -Mat3::Identity() / 3600.0;
  NoiseInputMat G = NoiseInputMat::Zero();
  G.block<3, 3>(kVel, kNoiseAccel) = Mat3::Identity();
  G.block<3, 3>(kAtt, kNoiseGyro) = -Mat3::Identity();
  G.block<3, 3>(kGyroBias, kNoiseGyroBias) = Mat3::Identity();
  G.block<3, 3>(kAccelBias, kNoiseAccelBias) = Mat3::Identity();
  NoiseDensityVec qc;
  qc << Vec3::Constant(3e-8), Vec3::Constant(2.5e-5), Vec3::Constant(2.7e-10), Vec3::Constant(5e-7);
  const double dt = 0.01;
  // Van Loan: expm([[-F, G Qc G^T], [0, F^T]] dt) = [[., Phi^-1 Qd], [0, Phi^T]].
  Eigen::Matrix<double, 30, 30> A = Eigen::Matrix<double, 30, 30>::Zero();
  A.block<15, 15>(0, 0) = -F * dt;
  A.block<15, 15>(0, 15) = G * qc.asDiagonal() * G.transpose() * dt;
  A.block<15, 15>(15, 15) = F.transpose() * dt;
  const Eigen::Matrix<double, 30, 30> B = A.exp();
  const StateMat Phi_exact = B.block<15, 15>(15, 15).transpose();
  const StateMat Qd_exact = Phi_exact * B.block<15, 15>(0, 15);
  const StateMat Phi = transition_matrix(F, dt, true);
  const StateMat Qd = discrete_process_noise(Phi, G, qc, dt);
  CHECK((Phi - Phi_exact).norm() < 1e-5 * Phi_exact.norm());
  // Trapezoidal Qd is second order in dt: relative error O((|F| dt)^2) ~ 1e-2 at |F| = 9.8.
  CHECK((Qd - Qd_exact).norm() < 2e-2 * Qd_exact.norm());
  CHECK((Qd - Qd_exact).norm() > 0.0);
}

TEST_CASE("the fused predictions equal Phi P Phi^T + Qd") {
  NavState nav;
  nav.lat_rad = 0.6;
  nav.height_m = 150.0;
  nav.vel_n = Vec3(12.0, -7.0, 0.4);
  nav.q_nb = quat_from_euler(Vec3(0.05, -0.02, 2.2));
  ImuNoise noise;
  noise.gyro_white_rad_s = 1.7e-3;
  noise.accel_white_m_s2 = 0.05;
  noise.gyro_markov_sigma_rad_s = 7e-4;
  noise.accel_markov_sigma_m_s2 = 0.03;
  StateMat F;
  NoiseInputMat G;
  error_model_jacobians<L15>(nav, Vec3(0.4, 0.9, -9.6), Vec3(0.01, -0.02, 0.3), noise, MagErrorModel{}, F, G);
  const double dt = 0.01;
  const NoiseDensityVec qc = noise_densities<L15>(noise, MagErrorModel{});
  const StateMat P0 = random_covariance(11);
  for (const bool second_order : {false, true}) {
    const StateMat Phi = transition_matrix(F, dt, second_order);
    StateMat expected = P0;
    kalman_predict(expected, Phi, discrete_process_noise(Phi, G, qc, dt));
    StateMat P = P0;
    if (second_order)
      kalman_predict_trapezoidal(P, Phi, process_noise(G, qc, dt));
    else
      kalman_predict_first_order(P, F, dt, process_noise(G, qc, dt));
    CHECK((P - expected).norm() < 1e-13 * expected.norm());
    CHECK((P - P.transpose()).norm() == 0.0);
  }
}
