// insfusion._core.Navigator: the streaming engine, one sample at a time.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cmath>

#include "convert.hpp"

namespace insfusion::py_bind {

namespace {

py::array_t<double> records_to_py(const Navigator& nav) {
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
}

}  // namespace

void bind_navigator(py::module_& m) {
  py::class_<Navigator>(m, "Navigator", "Streaming navigator on raw IMU increments (docs/algorithm.md §8).")
      .def(py::init([](const py::object& params, const py::object& init, double t0_s) {
             InitialState s = initial_from_py(init);
             s.t_s = t0_s;
             return Navigator(params_from_py(params), s);
           }),
           py::arg("params"), py::arg("init"), py::arg("t0_s"))
      .def("push_imu",
           [](Navigator& n, double t_s, const Vec3& dtheta_b, const Vec3& dvel_b, double var_att, double var_vel) {
             n.push_imu(t_s, dtheta_b, dvel_b, var_att, var_vel);
           },
           py::arg("t_s"), py::arg("dtheta_b_rad"), py::arg("dvel_b_m_s"), py::arg("var_att") = 0.0,
           py::arg("var_vel") = 0.0)
      .def("push_gnss",
           [](Navigator& n, double t_s, double lat_rad, double lon_rad, double height_m, const Vec3& std_ned_m,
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
             n.push_gnss(f);
           },
           py::arg("t_s"), py::arg("lat_rad"), py::arg("lon_rad"), py::arg("height_m"), py::arg("std_ned_m"),
           py::arg("vel_n_m_s") = py::none(), py::arg("std_vel_m_s") = py::none())
      .def("push_mag",
           [](Navigator& n, double t_s, const Vec3& field_b_T, const Vec3& model_n_T) {
             MagSample s;
             s.t_s = t_s;
             s.field_b_T = field_b_T;
             s.model_n_T = model_n_T;
             n.push_mag(s);
           },
           py::arg("t_s"), py::arg("field_b_T"), py::arg("model_n_T"))
      .def_property_readonly("time_s", &Navigator::time_s)
      .def_property_readonly("lat_rad", [](const Navigator& n) { return n.nav().lat_rad; })
      .def_property_readonly("lon_rad", [](const Navigator& n) { return n.nav().lon_rad; })
      .def_property_readonly("height_m", [](const Navigator& n) { return n.nav().height_m; })
      .def_property_readonly("vel_n_m_s", [](const Navigator& n) { return vec3_to_py(n.nav().vel_n); })
      .def_property_readonly("q_nb", [](const Navigator& n) {
        const Quat& q = n.nav().q_nb;
        py::array_t<double> out(4);
        out.mutable_at(0) = q.w();
        out.mutable_at(1) = q.x();
        out.mutable_at(2) = q.y();
        out.mutable_at(3) = q.z();
        return out;
      })
      .def_property_readonly("euler_rad", [](const Navigator& n) {
        return vec3_to_py(euler_from_dcm(n.nav().q_nb.toRotationMatrix()));
      })
      .def_property_readonly("gyro_bias_rad_s", [](const Navigator& n) { return vec3_to_py(n.gyro_bias_rad_s()); })
      .def_property_readonly("accel_bias_m_s2", [](const Navigator& n) { return vec3_to_py(n.accel_bias_m_s2()); })
      .def_property_readonly("covariance", [](const Navigator& n) { return StateMat(n.covariance()); })
      .def_property_readonly("queued", &Navigator::queued)
      .def("last_innovations", &records_to_py, "Records (R,10) left by the last push call.");
}

}  // namespace insfusion::py_bind
