#include "convert.hpp"

#include <pybind11/eigen.h>

#include <cmath>
#include <stdexcept>
#include <utility>

namespace insfusion::py_bind {

double get_number(const py::handle& obj, const char* name) {
  if (!py::hasattr(obj, name)) throw py::value_error(std::string("missing field '") + name + "'");
  try {
    return py::float_(obj.attr(name)).cast<double>();
  } catch (const py::error_already_set&) {
    throw py::value_error(std::string("field '") + name + "': expected a number");
  }
}

Vec3 get_vec3(const py::handle& obj, const char* name) {
  if (!py::hasattr(obj, name)) throw py::value_error(std::string("missing field '") + name + "'");
  const py::array_t<double, py::array::forcecast> a(obj.attr(name));
  if (a.ndim() != 1 || a.shape(0) != 3)
    throw py::value_error(std::string("field '") + name + "': expected 3 numbers");
  return Vec3(a.at(0), a.at(1), a.at(2));
}

bool get_bool(const py::handle& obj, const char* name) {
  if (!py::hasattr(obj, name)) throw py::value_error(std::string("missing field '") + name + "'");
  const py::object v = obj.attr(name);
  if (!py::isinstance<py::bool_>(v) && !py::isinstance(v, py::module_::import("numpy").attr("bool_")))
    throw py::value_error(std::string("field '") + name + "': expected true or false");
  return v.cast<bool>();
}

FilterParams params_from_py(const py::handle& obj) {
  FilterParams p;
  p.noise.imu_rate_hz = get_number(obj, "imu_rate_hz");
  p.noise.gyro_white_rad_s = get_number(obj, "gyro_white_rad_s");
  p.noise.accel_white_m_s2 = get_number(obj, "accel_white_m_s2");
  p.noise.gyro_markov_sigma_rad_s = get_number(obj, "gyro_markov_sigma_rad_s");
  p.noise.gyro_markov_time_s = get_number(obj, "gyro_markov_time_s");
  p.noise.accel_markov_sigma_m_s2 = get_number(obj, "accel_markov_sigma_m_s2");
  p.noise.accel_markov_time_s = get_number(obj, "accel_markov_time_s");
  p.noise.gyro_scale_sigma = get_number(obj, "gyro_scale_sigma");
  p.noise.accel_scale_sigma = get_number(obj, "accel_scale_sigma");
  p.noise.scale_time_s = get_number(obj, "scale_time_s");
  p.mag.use = get_bool(obj, "use_mag");
  p.mag.white_T = get_number(obj, "mag_white_T");
  p.mag.gate_fraction = get_number(obj, "mag_gate_fraction");
  p.mag.nis_gate = get_number(obj, "mag_nis_gate");
  p.mag.heading_nis_gate = get_number(obj, "mag_heading_nis_gate");
  p.mag.dip_gate_rad = get_number(obj, "mag_dip_gate_rad");
  p.mag.auto_window_s = get_number(obj, "mag_auto_window_s");
  p.mag.learned_fraction = get_number(obj, "mag_learned_fraction");
  p.mag.anchor.turn_rad = get_number(obj, "mag_anchor_turn_rad");
  p.mag.anchor.still_rate_rad_s = get_number(obj, "mag_anchor_still_rate_rad_s");
  p.mag.anchor.still_speed_m_s = get_number(obj, "mag_anchor_still_speed_m_s");
  const double fusion = get_number(obj, "mag_fusion");
  if (fusion != 0.0 && fusion != 1.0 && fusion != 2.0)
    throw py::value_error("field 'mag_fusion': expected 0 (vector), 1 (heading) or 2 (auto)");
  p.mag.fusion = static_cast<MagFusion>(static_cast<int>(fusion));
  p.mag.errors.bias_sigma_T = get_number(obj, "mag_bias_sigma_T");
  p.mag.errors.bias_time_s = get_number(obj, "mag_bias_time_s");
  p.mag.errors.field_sigma_T = get_vec3(obj, "field_error_sigma_T");
  p.mag.errors.field_time_s = get_number(obj, "field_error_time_s");
  p.layout.mag_bias = get_bool(obj, "mag_bias_states");
  p.layout.field_error = get_bool(obj, "field_error_states");
  p.layout.scale_factors = get_bool(obj, "scale_factor_states");
  p.gnss_pos_nis_gate = get_number(obj, "gnss_pos_nis_gate");
  p.gnss_vel_nis_gate = get_number(obj, "gnss_vel_nis_gate");
  p.gnss_reset_after_s = get_number(obj, "gnss_reset_after_s");
  p.lever_arm_b_m = get_vec3(obj, "lever_arm_b_m");
  p.second_order_phi = get_bool(obj, "second_order_phi");
  p.covariance_interval_s = get_number(obj, "covariance_interval_s");
  p.time_tolerance_s = get_number(obj, "time_tolerance_s");
  const std::pair<const char*, double> positive[] = {
      {"imu_rate_hz", p.noise.imu_rate_hz},          {"gyro_markov_time_s", p.noise.gyro_markov_time_s},
      {"accel_markov_time_s", p.noise.accel_markov_time_s}, {"scale_time_s", p.noise.scale_time_s},
      {"mag_white_T", p.mag.white_T},                {"mag_bias_time_s", p.mag.errors.bias_time_s},
      {"field_error_time_s", p.mag.errors.field_time_s}, {"mag_auto_window_s", p.mag.auto_window_s}};
  for (const auto& [name, value] : positive)
    if (!(value > 0.0) || !std::isfinite(value))
      throw py::value_error(std::string("field '") + name + "': expected a positive number");
  const std::pair<const char*, double> non_negative[] = {
      {"gyro_scale_sigma", p.noise.gyro_scale_sigma}, {"accel_scale_sigma", p.noise.accel_scale_sigma},
      {"mag_bias_sigma_T", p.mag.errors.bias_sigma_T}, {"mag_dip_gate_rad", p.mag.dip_gate_rad},
      {"mag_heading_nis_gate", p.mag.heading_nis_gate}, {"mag_learned_fraction", p.mag.learned_fraction},
      {"mag_anchor_turn_rad", p.mag.anchor.turn_rad}, {"mag_anchor_still_rate_rad_s", p.mag.anchor.still_rate_rad_s},
      {"mag_anchor_still_speed_m_s", p.mag.anchor.still_speed_m_s},
      {"gnss_pos_nis_gate", p.gnss_pos_nis_gate},     {"gnss_vel_nis_gate", p.gnss_vel_nis_gate},
      {"gnss_reset_after_s", p.gnss_reset_after_s}, {"covariance_interval_s", p.covariance_interval_s}};
  for (const auto& [name, value] : non_negative)
    if (!(value >= 0.0) || !std::isfinite(value))
      throw py::value_error(std::string("field '") + name + "': expected a number >= 0");
  if (!(p.mag.errors.field_sigma_T.array() >= 0.0).all())
    throw py::value_error("field 'field_error_sigma_T': expected 3 numbers >= 0");
  return p;
}

InitialState initial_from_py(const py::handle& obj, const LayoutFlags& layout) {
  InitialState s;
  s.nav.lat_rad = get_number(obj, "lat_rad");
  s.nav.lon_rad = get_number(obj, "lon_rad");
  s.nav.height_m = get_number(obj, "height_m");
  s.nav.vel_n = get_vec3(obj, "vel_n_m_s");
  const py::array_t<double, py::array::forcecast> q(obj.attr("q_nb"));
  if (q.ndim() != 1 || q.shape(0) != 4) throw py::value_error("field 'q_nb': expected 4 numbers (w, x, y, z)");
  s.nav.q_nb = Quat(q.at(0), q.at(1), q.at(2), q.at(3));
  if (!(s.nav.q_nb.norm() > 0.5)) throw py::value_error("field 'q_nb': expected a unit quaternion");
  s.nav.q_nb.normalize();
  s.estimates.gyro_bias_rad_s = get_vec3(obj, "gyro_bias_rad_s");
  s.estimates.accel_bias_m_s2 = get_vec3(obj, "accel_bias_m_s2");
  s.estimates.mag_bias_T = get_vec3(obj, "mag_bias_T");
  s.estimates.field_error_T = get_vec3(obj, "field_error_T");
  s.estimates.gyro_scale = get_vec3(obj, "gyro_scale");
  s.estimates.accel_scale = get_vec3(obj, "accel_scale");
  const int n = state_size(layout);
  const py::array_t<double, py::array::forcecast> P0(obj.attr("P0"));
  if (P0.ndim() != 2 || P0.shape(0) != n || P0.shape(1) != n)
    throw py::value_error("field 'P0': expected a " + std::to_string(n) + "x" + std::to_string(n) +
                          " matrix for this state layout");
  s.P0.resize(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) s.P0(i, j) = P0.at(i, j);
  const SensorEstimates& e = s.estimates;
  if (!s.P0.allFinite() || !s.nav.vel_n.allFinite() || !std::isfinite(s.nav.lat_rad) || !e.gyro_bias_rad_s.allFinite() ||
      !e.accel_bias_m_s2.allFinite() || !e.mag_bias_T.allFinite() || !e.field_error_T.allFinite() ||
      !e.gyro_scale.allFinite() || !e.accel_scale.allFinite())
    throw py::value_error("initial state: expected finite values");
  return s;
}

py::dict layout_to_py(const LayoutFlags& flags) {
  return with_layout(flags, [](auto layout) {
    using L = decltype(layout);
    py::dict d;
    d["size"] = L::kSize;
    const std::pair<const char*, int> blocks[] = {
        {"pos", L::kPos},              {"vel", L::kVel},            {"att", L::kAtt},
        {"gyro_bias", L::kGyroBias},   {"accel_bias", L::kAccelBias}, {"mag_bias", L::kMagBias},
        {"field_error", L::kFieldError}, {"gyro_scale", L::kGyroScale}, {"accel_scale", L::kAccelScale}};
    for (const auto& [name, index] : blocks)
      if (index != kAbsent) d[name] = index;
    return d;
  });
}

const double* checked_rows(const py::array& a, const char* name, py::ssize_t cols, std::size_t& rows) {
  if (!a.dtype().is(py::dtype::of<double>()))
    throw py::value_error(std::string(name) + ": expected a float64 array, got dtype " +
                          std::string(py::str(a.dtype())));
  if (a.ndim() != 2 || a.shape(1) != cols)
    throw py::value_error(std::string(name) + ": expected shape (n, " + std::to_string(cols) + "), got ndim " +
                          std::to_string(a.ndim()) + (a.ndim() >= 2 ? ", " + std::to_string(a.shape(1)) + " columns" : ""));
  if (!(a.flags() & py::array::c_style))
    throw py::value_error(std::string(name) + ": expected a C-contiguous array (use numpy.ascontiguousarray)");
  rows = static_cast<std::size_t>(a.shape(0));
  return static_cast<const double*>(a.data());
}

py::array_t<double> vec3_to_py(const Vec3& v) {
  py::array_t<double> out(3);
  for (int i = 0; i < 3; ++i) out.mutable_at(i) = v(i);
  return out;
}

}  // namespace insfusion::py_bind
