// insfusion._core.Navigator: the streaming engine, one sample at a time, for the state layout the
// parameters choose (one Python class over every layout); a refused sample raises ValueError.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cmath>

#include "streaming_navigator.hpp"

namespace insfusion::py_bind {

StreamingNavigator make_navigator(const py::object& params_obj, const py::object& init_obj, double t0_s,
                                  double gnss_delay_s) {
  const FilterParams params = params_from_py(params_obj);
  InitialState s = initial_from_py(init_obj, params.layout);
  s.t_s = t0_s;
  return with_layout(params.layout, [&](auto layout) {
    return StreamingNavigator{AnyNavigator(DelayedFixNavigator<decltype(layout)>(params, s, gnss_delay_s)),
                              params.layout};
  });
}

GnssFix gnss_fix(double t_s, double lat_rad, double lon_rad, double height_m, const Vec3& std_ned_m,
                 const py::object& vel_n_m_s, const py::object& std_vel_m_s) {
  GnssFix f;
  f.t_s = t_s;
  f.lat_rad = lat_rad;
  f.lon_rad = lon_rad;
  f.height_m = height_m;
  f.std_ned_m = std_ned_m;
  if (!vel_n_m_s.is_none()) {
    f.vel_n = vel_n_m_s.cast<Vec3>();
    f.std_vel_m_s = std_vel_m_s.is_none() ? Vec3::Constant(NAN) : std_vel_m_s.cast<Vec3>();
  }
  return f;
}

namespace {

py::array_t<double> records_to_py(const StreamingNavigator& n) {
  return n.visit_buffer([](const auto& nav) {
    py::array_t<double> out({py::ssize_t(nav.num_records()), py::ssize_t(kInnovationCols)});
    auto r = out.mutable_unchecked<2>();
    for (int i = 0; i < nav.num_records(); ++i) {
      const InnovationRecord& rec = nav.record(i);
      r(i, 0) = rec.t_s;
      r(i, 1) = static_cast<double>(rec.kind);
      r(i, 2) = static_cast<double>(rec.status);
      for (int j = 0; j < 3; ++j) r(i, 3 + j) = rec.z(j);
      for (int j = 0; j < 3; ++j) r(i, 6 + j) = rec.s_diag(j);
      r(i, 9) = rec.nis;
    }
    return out;
  });
}

template <typename Get>
auto estimate(Get get) {
  return [get](const StreamingNavigator& n) { return vec3_to_py(get(n.visit([](const auto& nav) { return nav.estimates(); }))); };
}

}  // namespace

void bind_navigator(py::module_& m) {
  py::class_<StreamingNavigator>(m, "Navigator",
                                 "Streaming navigator on raw IMU increments (docs/algorithm.md §8), for the state "
                                 "layout of the parameters (§0.1); GNSS fixes up to gnss_delay_s late are fused "
                                 "at their own time (§8d).")
      .def(py::init(&make_navigator), py::arg("params"), py::arg("init"), py::arg("t0_s"),
           py::arg("gnss_delay_s") = 0.0)
      .def("push_imu",
           [](StreamingNavigator& n, double t_s, const Float64Array& dtheta_b, const Float64Array& dvel_b,
              double var_att, double var_vel) {
             const Vec3 dtheta = three(dtheta_b, "dtheta_b_rad"), dvel = three(dvel_b, "dvel_b_m_s");
             n.visit([&](auto& nav) { nav.push_imu(t_s, dtheta, dvel, var_att, var_vel); });
           },
           py::arg("t_s"), py::arg("dtheta_b_rad"), py::arg("dvel_b_m_s"), py::arg("var_att") = 0.0,
           py::arg("var_vel") = 0.0)
      .def("push_gnss",
           [](StreamingNavigator& n, double t_s, double lat_rad, double lon_rad, double height_m,
              const Vec3& std_ned_m, const py::object& vel_n_m_s, const py::object& std_vel_m_s) {
             const GnssFix f = gnss_fix(t_s, lat_rad, lon_rad, height_m, std_ned_m, vel_n_m_s, std_vel_m_s);
             n.visit([&](auto& nav) { nav.push_gnss(f); });
           },
           py::arg("t_s"), py::arg("lat_rad"), py::arg("lon_rad"), py::arg("height_m"), py::arg("std_ned_m"),
           py::arg("vel_n_m_s") = py::none(), py::arg("std_vel_m_s") = py::none())
      .def("push_mag",
           [](StreamingNavigator& n, double t_s, const Float64Array& field_b_T, const Float64Array& model_n_T) {
             MagSample s;
             s.t_s = t_s;
             s.field_b_T = three(field_b_T, "field_b_T");
             s.model_n_T = three(model_n_T, "model_n_T");
             n.visit([&](auto& nav) { nav.push_mag(s); });
           },
           py::arg("t_s"), py::arg("field_b_T"), py::arg("model_n_T"))
      .def_property_readonly("time_s", [](const StreamingNavigator& n) { return n.visit([](const auto& nav) { return nav.time_s(); }); })
      .def_property_readonly("lat_rad", [](const StreamingNavigator& n) { return n.visit([](const auto& nav) { return nav.nav().lat_rad; }); })
      .def_property_readonly("lon_rad", [](const StreamingNavigator& n) { return n.visit([](const auto& nav) { return nav.nav().lon_rad; }); })
      .def_property_readonly("height_m", [](const StreamingNavigator& n) { return n.visit([](const auto& nav) { return nav.nav().height_m; }); })
      .def_property_readonly("vel_n_m_s", [](const StreamingNavigator& n) {
        return vec3_to_py(n.visit([](const auto& nav) { return nav.nav().vel_n; }));
      })
      .def_property_readonly("q_nb", [](const StreamingNavigator& n) {
        const Quat q = n.visit([](const auto& nav) { return nav.nav().q_nb; });
        py::array_t<double> out(4);
        out.mutable_at(0) = q.w();
        out.mutable_at(1) = q.x();
        out.mutable_at(2) = q.y();
        out.mutable_at(3) = q.z();
        return out;
      })
      .def_property_readonly("euler_rad", [](const StreamingNavigator& n) {
        return vec3_to_py(n.visit([](const auto& nav) { return euler_from_dcm(nav.nav().q_nb.toRotationMatrix()); }));
      })
      .def_property_readonly("gyro_bias_rad_s", estimate([](const SensorEstimates& e) { return e.gyro_bias_rad_s; }))
      .def_property_readonly("accel_bias_m_s2", estimate([](const SensorEstimates& e) { return e.accel_bias_m_s2; }))
      .def_property_readonly("mag_bias_T", estimate([](const SensorEstimates& e) { return e.mag_bias_T; }))
      .def_property_readonly("field_error_T", estimate([](const SensorEstimates& e) { return e.field_error_T; }))
      .def_property_readonly("gyro_scale", estimate([](const SensorEstimates& e) { return e.gyro_scale; }))
      .def_property_readonly("accel_scale", estimate([](const SensorEstimates& e) { return e.accel_scale; }))
      .def_property_readonly("mag_mode", [](const StreamingNavigator& n) {
        return n.visit([](const auto& nav) { return nav.mag_heading_mode() ? 1 : 0; });
      }, "The magnetometer's fusion for the next sample: 0 vector, 1 heading (docs/algorithm.md §5a).")
      .def_property_readonly("covariance", [](const StreamingNavigator& n) {
        return n.visit([](const auto& nav) { return Eigen::MatrixXd(nav.covariance()); });
      })
      .def_property_readonly("layout", [](const StreamingNavigator& n) { return layout_to_py(n.layout); })
      .def_property_readonly("covariance_repairs", [](const StreamingNavigator& n) {
        return n.visit([](const auto& nav) { return nav.covariance_repairs(); });
      })
      .def_property_readonly("queued", [](const StreamingNavigator& n) { return n.visit([](const auto& nav) { return nav.queued(); }); })
      .def_property_readonly("late_fixes", [](const StreamingNavigator& n) {
        return n.visit_buffer([](const auto& nav) { return nav.replays(); });
      }, "How many GNSS fixes arrived after the state time and were fused at theirs (docs/algorithm.md §8d).")
      .def("last_innovations", &records_to_py, "Records (R,10) left by the last push call.");
}

}  // namespace insfusion::py_bind
