// The streaming engine behind insfusion._core.Navigator: the navigator (late GNSS fixes accepted up
// to its delay, docs/algorithm.md §8d) for the state layout the parameters choose, and the
// arguments its pushes take.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <cmath>
#include <string>
#include <variant>

#include "convert.hpp"
#include "insfusion/delayed_fixes.hpp"

namespace insfusion::py_bind {

using AnyNavigator =
    std::variant<DelayedFixNavigator<StateLayout<false, false, false>>, DelayedFixNavigator<StateLayout<true, false, false>>,
                 DelayedFixNavigator<StateLayout<false, true, false>>, DelayedFixNavigator<StateLayout<true, true, false>>,
                 DelayedFixNavigator<StateLayout<false, false, true>>, DelayedFixNavigator<StateLayout<true, false, true>>,
                 DelayedFixNavigator<StateLayout<false, true, true>>, DelayedFixNavigator<StateLayout<true, true, true>>>;

/// The navigator and the layout it was made for.
struct StreamingNavigator {
  AnyNavigator engine;
  LayoutFlags layout;

  /// f(DelayedFixNavigator&): the pushes and what the delay buffer knows.
  template <typename Fn>
  decltype(auto) visit(Fn&& f) {
    return std::visit(std::forward<Fn>(f), engine);
  }
  template <typename Fn>
  decltype(auto) visit_buffer(Fn&& f) const {
    return std::visit(std::forward<Fn>(f), engine);
  }
  /// f(const Navigator&): the state.
  template <typename Fn>
  decltype(auto) visit(Fn&& f) const {
    return std::visit([&](const auto& buffer) -> decltype(auto) { return f(buffer.current()); }, engine);
  }
};

StreamingNavigator make_navigator(const py::object& params_obj, const py::object& init_obj, double t0_s,
                                  double gnss_delay_s);

/// Three numbers from a float64 array (a NumPy row: no copy) or any sequence (converted): the
/// streaming hot path, a few times cheaper than Eigen's type caster.
using Float64Array = py::array_t<double, py::array::c_style | py::array::forcecast>;
inline Vec3 three(const Float64Array& a, const char* what) {
  if (a.size() != 3) throw py::value_error(std::string(what) + ": expected 3 numbers, got " + std::to_string(a.size()));
  const double* p = a.data();
  return Vec3(p[0], p[1], p[2]);
}

/// A GNSS fix from push_gnss's arguments; no velocity (vel_n NaN) when vel_n_m_s is None.
GnssFix gnss_fix(double t_s, double lat_rad, double lon_rad, double height_m, const Vec3& std_ned_m,
                 const py::object& vel_n_m_s, const py::object& std_vel_m_s);

}  // namespace insfusion::py_bind
