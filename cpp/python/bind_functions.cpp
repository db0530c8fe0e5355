// The core's building blocks, one function each, so that tests can cross-check them against
// the NumPy reference function by function; the state layout is that of the params argument.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "convert.hpp"

namespace insfusion::py_bind {

namespace {

NavState nav_from(double lat, double lon, double h, const Vec3& vel_n, const Eigen::Vector4d& q_wxyz) {
  NavState s;
  s.lat_rad = lat;
  s.lon_rad = lon;
  s.height_m = h;
  s.vel_n = vel_n;
  s.q_nb = Quat(q_wxyz(0), q_wxyz(1), q_wxyz(2), q_wxyz(3)).normalized();
  return s;
}

Eigen::Vector4d wxyz(const Quat& q) { return Eigen::Vector4d(q.w(), q.x(), q.y(), q.z()); }

template <int M, int N>
py::tuple block_to_py(const MeasurementBlock<M, N>& b) {
  return py::make_tuple(Eigen::VectorXd(b.z), Eigen::MatrixXd(b.H), Eigen::VectorXd(b.r));
}

template <int N>
using Mat = Eigen::Matrix<double, N, N>;

/// Call f(std::integral_constant<int, n>) for a supported state size n.
template <typename Fn>
decltype(auto) with_size(Eigen::Index n, Fn&& f) {
  switch (n) {
    case 15: return f(std::integral_constant<int, 15>{});
    case 18: return f(std::integral_constant<int, 18>{});
    case 21: return f(std::integral_constant<int, 21>{});
    case 24: return f(std::integral_constant<int, 24>{});
    case 27: return f(std::integral_constant<int, 27>{});
    default: throw py::value_error("expected a state size of 15, 18, 21, 24 or 27, got " + std::to_string(n));
  }
}

template <int M, int N>
py::tuple update_fixed(const Eigen::VectorXd& x0, const Eigen::MatrixXd& P0, const Eigen::VectorXd& z,
                       const Eigen::MatrixXd& H, const Eigen::VectorXd& r, const py::object& gain_mask) {
  Eigen::Matrix<double, N, 1> x = x0;
  Mat<N> P = P0;
  MeasurementBlock<M, N> b{z, H, r};
  const InnovationStats<M> st = innovation_stats(P, b);
  Eigen::Matrix<double, N, 1> mask = Eigen::Matrix<double, N, 1>::Ones();
  if (!gain_mask.is_none()) {
    const Eigen::VectorXd m = gain_mask.cast<Eigen::VectorXd>();
    if (m.size() != N) throw py::value_error("gain_mask: expected one 0 or 1 per state");
    mask = m;
  }
  kalman_update(x, P, b, &mask);
  return py::make_tuple(Eigen::VectorXd(x), Eigen::MatrixXd(P), st.nis);
}

}  // namespace

void bind_functions(py::module_& m) {
  m.def("meridian_radius_m", &meridian_radius_m);
  m.def("prime_vertical_radius_m", &prime_vertical_radius_m);
  m.def("normal_gravity_m_s2", &normal_gravity_m_s2);
  m.def("omega_ie_n", &omega_ie_n);
  m.def("omega_en_n", &omega_en_n);
  m.def("skew", &skew);
  m.def("dcm_from_euler", &dcm_from_euler);
  m.def("euler_from_dcm", &euler_from_dcm);
  m.def("quat_from_rotvec", [](const Vec3& r) { return wxyz(quat_from_rotvec(r)); });
  m.def("rotvec_from_dcm", &rotvec_from_dcm);
  m.def("wrap_pi", &wrap_pi);
  m.def("azimuth_rad", &azimuth_rad);
  m.def("dip_rad", &dip_rad);
  m.def(
      "mechanize",
      [](double lat, double lon, double h, const Vec3& vel_n, const Eigen::Vector4d& q_nb, const Vec3& dtheta_b,
         const Vec3& dvel_b, const Vec3& dtheta_prev_b, const Vec3& dvel_prev_b, double dt) {
        NavState s = nav_from(lat, lon, h, vel_n, q_nb);
        mechanize(s, ImuIncrement{dtheta_b, dvel_b}, ImuIncrement{dtheta_prev_b, dvel_prev_b}, dt);
        return py::make_tuple(s.lat_rad, s.lon_rad, s.height_m, Vec3(s.vel_n), wxyz(s.q_nb));
      },
      "One strapdown step on compensated increments; returns (lat, lon, h, vel_n, q_nb).");
  m.def(
      "error_model_jacobians",
      [](double lat, double lon, double h, const Vec3& vel_n, const Eigen::Vector4d& q_nb, const Vec3& f_b,
         const Vec3& omega_ib_b, const py::object& params_obj) {
        const FilterParams p = params_from_py(params_obj);
        return with_layout(p.layout, [&](auto layout) {
          using L = decltype(layout);
          typename L::Mat F;
          typename L::NoiseInput G;
          error_model_jacobians<L>(nav_from(lat, lon, h, vel_n, q_nb), f_b, omega_ib_b, p.noise, p.mag.errors, F, G);
          return py::make_tuple(Eigen::MatrixXd(F), Eigen::MatrixXd(G));
        });
      },
      "Continuous F (n x n) and G (n x n-3) at the state, with the compensated f_b and omega_ib_b.");
  m.def("noise_densities", [](const py::object& params_obj) {
    const FilterParams p = params_from_py(params_obj);
    return with_layout(p.layout, [&](auto layout) {
      return Eigen::VectorXd(noise_densities<decltype(layout)>(p.noise, p.mag.errors));
    });
  });
  m.def("transition_matrix", [](const Eigen::MatrixXd& F, double dt, bool second_order) {
    return Eigen::MatrixXd(transition_matrix(F, dt, second_order));
  });
  m.def("discrete_process_noise",
        [](const Eigen::MatrixXd& Phi, const Eigen::MatrixXd& G, const Eigen::VectorXd& qc, double dt) {
          return Eigen::MatrixXd(discrete_process_noise(Phi, G, qc, dt));
        });
  m.def("kalman_update",
        [](const Eigen::VectorXd& x, const Eigen::MatrixXd& P, const Eigen::VectorXd& z, const Eigen::MatrixXd& H,
           const Eigen::VectorXd& r, const py::object& gain_mask) {
          if (P.rows() != x.size() || P.cols() != x.size() || H.cols() != x.size() || H.rows() != z.size() ||
              r.size() != z.size())
            throw py::value_error("kalman_update: inconsistent sizes of x, P, z, H, r");
          return with_size(x.size(), [&](auto n) {
            if (z.size() == 1) return update_fixed<1, decltype(n)::value>(x, P, z, H, r, gain_mask);
            if (z.size() == 3) return update_fixed<3, decltype(n)::value>(x, P, z, H, r, gain_mask);
            throw py::value_error("kalman_update: expected a block of 1 or 3 rows");
          });
        },
        py::arg("x"), py::arg("P"), py::arg("z"), py::arg("H"), py::arg("r"), py::arg("gain_mask") = py::none(),
        "Sequential Joseph update of (x, P) by a block (the gain times gain_mask, 0 or 1 per state); returns (x, P, nis "
        "before the update).");
  m.def("gnss_position_block",
        [](double lat, double lon, double h, const Vec3& vel_n, const Eigen::Vector4d& q_nb, const Vec3& lever_b,
           double fix_lat, double fix_lon, double fix_h, const Vec3& std_ned, const py::object& params_obj) {
          GnssFix f;
          f.lat_rad = fix_lat;
          f.lon_rad = fix_lon;
          f.height_m = fix_h;
          f.std_ned_m = std_ned;
          return with_layout(params_from_py(params_obj).layout, [&](auto layout) {
            return block_to_py(gnss_position_block<decltype(layout)>(nav_from(lat, lon, h, vel_n, q_nb), lever_b, f));
          });
        });
  m.def("gnss_velocity_block",
        [](double lat, double lon, double h, const Vec3& vel_n, const Eigen::Vector4d& q_nb, const Vec3& lever_b,
           const Vec3& omega_ib_b, const Vec3& fix_vel_n, const Vec3& std_vel, const py::object& params_obj) {
          GnssFix f;
          f.vel_n = fix_vel_n;
          f.std_vel_m_s = std_vel;
          return with_layout(params_from_py(params_obj).layout, [&](auto layout) {
            return block_to_py(
                gnss_velocity_block<decltype(layout)>(nav_from(lat, lon, h, vel_n, q_nb), lever_b, omega_ib_b, f));
          });
        });
  // q_jacobian_nb (w, x, y, z): the attitude of H's attitude-dependent columns (§5b); None = q_nb
  const auto jacobian_attitude = [](const NavState& nav, const py::object& q_jacobian_nb) {
    if (q_jacobian_nb.is_none()) return nav.q_nb;
    const auto q = q_jacobian_nb.cast<Eigen::Vector4d>();
    return Quat(q(0), q(1), q(2), q(3)).normalized();
  };
  m.def("magnetometer_block", [=](double lat, double lon, double h, const Vec3& vel_n, const Eigen::Vector4d& q_nb,
                                 const Vec3& m_used_b, const Vec3& m_n_hat, const py::object& params_obj,
                                 const py::object& q_jacobian_nb) {
    const FilterParams p = params_from_py(params_obj);
    const NavState nav = nav_from(lat, lon, h, vel_n, q_nb);
    return with_layout(p.layout, [&](auto layout) {
      return block_to_py(magnetometer_block<decltype(layout)>(nav, m_used_b, m_n_hat, p.mag.white_T,
                                                              jacobian_attitude(nav, q_jacobian_nb)));
    });
  }, py::arg("lat"), py::arg("lon"), py::arg("h"), py::arg("vel_n"), py::arg("q_nb"), py::arg("m_used_b"),
     py::arg("m_n_hat"), py::arg("params"), py::arg("q_jacobian_nb") = py::none());
  m.def("magnetometer_heading_block", [=](double lat, double lon, double h, const Vec3& vel_n,
                                         const Eigen::Vector4d& q_nb, const Vec3& m_used_b, const Vec3& m_n_hat,
                                         const py::object& params_obj, const py::object& q_jacobian_nb) {
    const FilterParams p = params_from_py(params_obj);
    const NavState nav = nav_from(lat, lon, h, vel_n, q_nb);
    return with_layout(p.layout, [&](auto layout) {
      return block_to_py(magnetometer_heading_block<decltype(layout)>(nav, m_used_b, m_n_hat, p.mag.white_T,
                                                                      p.mag.errors.field_sigma_T,
                                                                      jacobian_attitude(nav, q_jacobian_nb)));
    });
  }, py::arg("lat"), py::arg("lon"), py::arg("h"), py::arg("vel_n"), py::arg("q_nb"), py::arg("m_used_b"),
     py::arg("m_n_hat"), py::arg("params"), py::arg("q_jacobian_nb") = py::none());
  m.def("magnetometer_magnitude_block", [](const Vec3& m_used_b, const Vec3& m_n_hat, const Eigen::MatrixXd& P,
                                           const py::object& params_obj) {
    const FilterParams p = params_from_py(params_obj);
    return with_layout(p.layout, [&](auto layout) {
      using L = decltype(layout);
      if (P.rows() != L::kSize || P.cols() != L::kSize) throw py::value_error("P: expected n x n for the layout");
      return block_to_py(magnetometer_magnitude_block<L>(m_used_b, m_n_hat, p.mag.white_T, typename L::Mat(P)));
    });
  });
  m.def("magnitude_check_passes", [](const Eigen::MatrixXd& P, const Vec3& m_used_b, const Vec3& m_n_hat,
                                     const py::object& params_obj) {
    const FilterParams p = params_from_py(params_obj);
    return with_layout(p.layout, [&](auto layout) {
      using L = decltype(layout);
      if (P.rows() != L::kSize || P.cols() != L::kSize) throw py::value_error("P: expected n x n for the layout");
      return magnitude_check_passes<L>(typename L::Mat(P), m_used_b, m_n_hat, p.mag.gate_fraction);
    });
  });
  m.def("dip_check_passes", &dip_check_passes, py::arg("u_n"), py::arg("m_n_hat"), py::arg("dip_gate_rad"));
}

}  // namespace insfusion::py_bind
