// insfusion._core.SampleNavigator, the base of insfusion.Navigator: the streaming engine fed as a
// driver hands samples over (docs/algorithm.md §8b), one call into C++ per sample:
// - push_imu takes the sample's mean rates over the interval since the last one (rad/s, m/s^2),
//   turned into increments: dtheta = w (t - t_prev), dvel = f (t - t_prev);
// - push_mag without a model field takes the one model_field(t_s, lat_rad, lon_rad, height_m)
//   gave at the current position, asked again every field_refresh_s of sample time (model_field
//   must hold no reference to the navigator: this class takes no part in the garbage collector's
//   cycle detection, so such a cycle would never be freed);
// - a sample the core refuses that holds a non-finite number is dropped and counted by reason in
//   `dropped` (the core refuses before it changes anything); any other refusal (time going
//   backwards, a negative variance) is raised.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cmath>
#include <map>
#include <stdexcept>
#include <string>
#include <utility>

#include "streaming_navigator.hpp"

namespace insfusion::py_bind {

namespace {

constexpr const char* kImuDrop = "imu: a non-finite time, rate or variance";
constexpr const char* kGnssDrop = "gnss: a non-finite time, position or position 1-sigma";
constexpr const char* kMagDrop = "magnetometer: a non-finite time, field or model field";

struct SampleNavigator : StreamingNavigator {
  py::object model_field;   // None: every magnetometer sample brings its model field
  double field_refresh_s = 10.0;
  double field_t_s = -INFINITY;
  Vec3 field_n_T = Vec3::Zero();
  std::map<std::string, long long> dropped;

  /// push(); when the core refuses the sample and finite() says it holds a non-finite number,
  /// the sample is counted under reason instead, else the refusal is raised.
  template <typename Push, typename Finite>
  void push_or_drop(const char* reason, Push&& push, Finite&& finite) {
    try {
      push();
    } catch (const std::invalid_argument&) {
      if (finite()) throw;
      ++dropped[reason];
    }
  }

  /// The model field for a sample at t_s (finite): model_field's, refreshed every field_refresh_s.
  const Vec3& model_field_at(double t_s) {
    if (model_field.is_none())
      throw py::value_error("push_mag: model_n_T: expected 3 numbers (this navigator was given no model_field)");
    if (t_s - field_t_s >= field_refresh_s) {
      const NavState s = std::as_const(*this).visit([](const auto& nav) { return nav.nav(); });
      field_n_T = three(model_field(t_s, s.lat_rad, s.lon_rad, s.height_m).cast<Float64Array>(),
                        "model_field(t_s, lat_rad, lon_rad, height_m)");
      field_t_s = t_s;
    }
    return field_n_T;
  }
};

bool finite(const Vec3& v) { return v.allFinite(); }

}  // namespace

void bind_sample_navigator(py::module_& m) {
  py::class_<SampleNavigator, StreamingNavigator>(
      m, "SampleNavigator",
      "Navigator fed sample by sample (docs/algorithm.md §8b): IMU rates, the model field from "
      "model_field(t_s, lat_rad, lon_rad, height_m) when a magnetometer sample has none, non-finite "
      "samples dropped and counted in `dropped`.")
      .def(py::init([](const py::object& params, const py::object& init, double t0_s, double gnss_delay_s,
                       const py::object& model_field, double field_refresh_s) {
             SampleNavigator n{make_navigator(params, init, t0_s, gnss_delay_s)};
             n.model_field = model_field;
             n.field_refresh_s = field_refresh_s;
             return n;
           }),
           py::arg("params"), py::arg("init"), py::arg("t0_s"), py::arg("gnss_delay_s") = 0.0,
           py::arg("model_field") = py::none(), py::arg("field_refresh_s") = 10.0)
      .def("push_imu",
           [](SampleNavigator& n, double t_s, const Float64Array& gyro, const Float64Array& accel,
              double var_att_rad2, double var_vel_m2_s2) {
             const Vec3 w = three(gyro, "gyro_rad_s"), f = three(accel, "accel_m_s2");
             n.push_or_drop(
                 kImuDrop,
                 [&] {
                   n.visit([&](auto& nav) {
                     const double dt = t_s - nav.time_s();   // push_imu checks the order
                     nav.push_imu(t_s, w * dt, f * dt, var_att_rad2, var_vel_m2_s2);
                   });
                 },
                 [&] { return std::isfinite(t_s) && finite(w) && finite(f) && std::isfinite(var_att_rad2) &&
                              std::isfinite(var_vel_m2_s2); });
           },
           py::arg("t_s"), py::arg("gyro_rad_s"), py::arg("accel_m_s2"), py::arg("var_att_rad2") = 0.0,
           py::arg("var_vel_m2_s2") = 0.0,
           "The sample's mean rates over (previous t, t_s]; the optional variances per axis are what this "
           "interval's increments may be off by beyond the noise model (docs/algorithm.md §8, e.g. a clipped "
           "sample).")
      .def("push_gnss",
           [](SampleNavigator& n, double t_s, double lat_rad, double lon_rad, double height_m,
              const Vec3& std_ned_m, const py::object& vel_n_m_s, const py::object& std_vel_m_s) {
             const GnssFix f = gnss_fix(t_s, lat_rad, lon_rad, height_m, std_ned_m, vel_n_m_s, std_vel_m_s);
             n.push_or_drop(
                 kGnssDrop, [&] { n.visit([&](auto& nav) { nav.push_gnss(f); }); },
                 [&] {
                   const bool vel_given = !vel_n_m_s.is_none();
                   return std::isfinite(t_s) && std::isfinite(lat_rad) && std::isfinite(lon_rad) &&
                          std::isfinite(height_m) && finite(std_ned_m) && (!vel_given || finite(f.vel_n)) &&
                          (!vel_given || std_vel_m_s.is_none() || finite(f.std_vel_m_s));
                 });
           },
           py::arg("t_s"), py::arg("lat_rad"), py::arg("lon_rad"), py::arg("height_m"), py::arg("std_ned_m"),
           py::arg("vel_n_m_s") = py::none(), py::arg("std_vel_m_s") = py::none(),
           "A GNSS fix (rad, m; position 1-sigma N, E, D in m); its velocity (NED, m/s) and velocity 1-sigma "
           "optional.")
      .def("push_mag",
           [](SampleNavigator& n, double t_s, const Float64Array& field_b_T, const py::object& model_n_T) {
             MagSample s;
             s.t_s = t_s;
             s.field_b_T = three(field_b_T, "field_b_T");
             if (!std::isfinite(t_s)) {   // before a model field is asked for at that time
               ++n.dropped[kMagDrop];
               return;
             }
             s.model_n_T = model_n_T.is_none() ? n.model_field_at(t_s) : three(model_n_T.cast<Float64Array>(), "model_n_T");
             n.push_or_drop(
                 kMagDrop, [&] { n.visit([&](auto& nav) { nav.push_mag(s); }); },
                 [&] { return finite(s.field_b_T) && finite(s.model_n_T); });
           },
           py::arg("t_s"), py::arg("field_b_T"), py::arg("model_n_T") = py::none(),
           "A magnetometer sample (body, T) against the model field (NED, T); without model_n_T, the one "
           "model_field gave at the current position within the last field_refresh_s.")
      .def_property_readonly("dropped", [](const SampleNavigator& n) {
        py::dict out;
        for (const auto& [reason, count] : n.dropped) out[py::str(reason)] = count;
        return out;
      }, "The samples dropped for a non-finite number, by reason.");
}

}  // namespace insfusion::py_bind
