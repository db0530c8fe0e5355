// insfusion._core.run_batch, free_inertial and euler_std: whole arrays, GIL released, float64 inputs not copied.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <string>

#include "convert.hpp"
#include "insfusion/euler_covariance.hpp"
#include "insfusion/smoother.hpp"

namespace insfusion::py_bind {

namespace {

/// The per-row state arrays of a batch run (§8 rows), allocated once and filled by the driver.
struct StateArrays {
  py::array_t<double> nav, std_dev, extra, cov, bias;
  StateArrays(std::size_t rows, int n_states)
      : nav({py::ssize_t(rows), py::ssize_t(kNavCols)}),
        std_dev({py::ssize_t(rows), py::ssize_t(n_states)}),
        extra({py::ssize_t(rows), py::ssize_t(n_states - kBaseStates)}),
        cov({py::ssize_t(rows), py::ssize_t(3), py::ssize_t(3), py::ssize_t(3)}),
        bias({py::ssize_t(rows), py::ssize_t(kBiasCols)}) {}
  BatchOutputs outputs() {
    BatchOutputs out;
    out.nav = nav.mutable_data();
    out.std_dev = std_dev.mutable_data();
    out.cov_blocks = cov.mutable_data();
    out.bias = bias.mutable_data();
    out.extra = extra.mutable_data();
    return out;
  }
  py::dict to_dict() const {
    py::dict d;
    d["nav"] = nav;
    d["std"] = std_dev;
    d["cov_blocks"] = cov;
    d["bias"] = bias;
    d["extra"] = extra;
    return d;
  }
};

py::dict run_batch_py(const py::object& params_obj, const py::object& init_obj, const py::array& imu,
                      const py::array& gnss, const py::array& mag, const py::object& imu_increment_var, bool smooth,
                      long long checkpoint_rows) {
  const FilterParams params = params_from_py(params_obj);
  const InitialState init = initial_from_py(init_obj, params.layout);
  const int n_states = state_size(params.layout);
  BatchInputs in;
  in.imu = checked_rows(imu, "imu", kImuCols, in.n_imu);
  in.gnss = checked_rows(gnss, "gnss", kGnssCols, in.n_gnss);
  in.mag = checked_rows(mag, "mag", kMagCols, in.n_mag);
  if (in.n_imu < 1) throw py::value_error("imu: expected at least one row");
  py::array var_rows;  // holds the array alive while the driver reads it
  if (!imu_increment_var.is_none()) {
    std::size_t n_var = 0;
    var_rows = imu_increment_var.cast<py::array>();
    in.imu_increment_var = checked_rows(var_rows, "imu_increment_var", kImuVarCols, n_var);
    if (n_var != in.n_imu)
      throw py::value_error("imu_increment_var: expected " + std::to_string(in.n_imu) + " rows (one per imu row), got " +
                            std::to_string(n_var));
  }
  StateArrays filtered(in.n_imu, n_states);
  py::array_t<double> innov({static_cast<py::ssize_t>(innovation_capacity(in)), py::ssize_t(kInnovationCols)});
  BatchOutputs out = filtered.outputs();
  out.innovations = innov.mutable_data();
  py::dict result = filtered.to_dict();
  if (smooth) {
    if (checkpoint_rows < 1) throw py::value_error("checkpoint_rows: expected at least 1, got " + std::to_string(checkpoint_rows));
    StateArrays smoothed(in.n_imu, n_states);
    BatchOutputs smoothed_out = smoothed.outputs();
    SmootherSummary summary;
    {
      py::gil_scoped_release release;
      summary = run_batch_smoothed(params, init, in, out, smoothed_out, static_cast<std::size_t>(checkpoint_rows));
    }
    result["smoothed"] = smoothed.to_dict();
    result["smoothed"]["heading_hold_released"] = summary.heading_hold_released;
  } else {
    py::gil_scoped_release release;
    run_batch(params, init, in, out);
  }
  result["layout"] = layout_to_py(params.layout);
  result["innovations"] = innov[py::slice(0, static_cast<py::ssize_t>(out.n_innovations), 1)];
  result["covariance_repairs"] = out.covariance_repairs;
  return result;
}

py::array_t<double> free_inertial_py(const py::object& init_obj, const py::array& imu) {
  const InitialState init = initial_from_py(init_obj, LayoutFlags{});
  std::size_t n_imu = 0;
  const double* data = checked_rows(imu, "imu", kImuCols, n_imu);
  if (n_imu < 1) throw py::value_error("imu: expected at least one row");
  py::array_t<double> nav({static_cast<py::ssize_t>(n_imu), py::ssize_t(kNavCols)});
  double* out = nav.mutable_data();
  {
    py::gil_scoped_release release;
    run_free_inertial(init.nav, data, n_imu, out);
  }
  return nav;
}

/// euler_std (euler_covariance.hpp) row by row; the arrays may be strided views (P_att is the
/// attitude block of cov_blocks, cov_blocks[:, 2]).
py::array_t<double> euler_std_py(const py::array_t<double>& euler_rad, const py::array_t<double>& P_att) {
  if (euler_rad.ndim() != 2 || euler_rad.shape(1) != 3)
    throw py::value_error("euler_rad: expected (N, 3) roll, pitch, yaw rows");
  const py::ssize_t n = euler_rad.shape(0);
  if (P_att.ndim() != 3 || P_att.shape(0) != n || P_att.shape(1) != 3 || P_att.shape(2) != 3)
    throw py::value_error("P_att: expected (" + std::to_string(n) + ", 3, 3), one 3x3 covariance per euler_rad row");
  py::array_t<double> out({n, py::ssize_t(3)});
  const auto e = euler_rad.unchecked<2>();
  const auto P = P_att.unchecked<3>();
  auto o = out.mutable_unchecked<2>();
  {
    py::gil_scoped_release release;
    for (py::ssize_t k = 0; k < n; ++k) {
      Mat3 Pk;
      for (int i = 0; i < 3; ++i)
        for (int j = 0; j < 3; ++j) Pk(i, j) = P(k, i, j);
      const Vec3 s = euler_std(Vec3(e(k, 0), e(k, 1), e(k, 2)), Pk);
      for (int i = 0; i < 3; ++i) o(k, i) = s(i);
    }
  }
  return out;
}

}  // namespace

void bind_batch(py::module_& m) {
  m.def("run_batch", &run_batch_py, py::arg("params"), py::arg("init"), py::arg("imu"), py::arg("gnss"),
        py::arg("mag"), py::arg("imu_increment_var") = py::none(), py::arg("smooth") = false,
        py::arg("checkpoint_rows") = static_cast<long long>(kDefaultCheckpointRows),
        "Run the navigator over whole arrays (docs/algorithm.md §8-9); imu_increment_var (N,2) optional. "
        "Returns a dict: nav (N,10), std (N,n), cov_blocks (N,3,3,3), bias (N,6), extra (N,n-15: the "
        "optional blocks' estimates in layout order), innovations (R,10), layout (block offsets), covariance_repairs (§8b). "
        "smooth=True adds 'smoothed': the same five row arrays from the fixed-interval smoother (§10), "
        "which keeps a checkpoint every checkpoint_rows rows, and 'heading_hold_released' (bool: the smoother "
        "ran on a pass of its own with the heading gain not held off roll and pitch).");
  m.def("layout", [](const py::object& params) { return layout_to_py(params_from_py(params).layout); },
        py::arg("params"), "The state layout the parameters choose: {'size': n, block name: offset, ...}.");
  m.def("free_inertial", &free_inertial_py, py::arg("init"), py::arg("imu"),
        "Free inertial navigation over raw increments imu (N,7) from the initial state; (N,10) rows.");
  m.def("euler_std", &euler_std_py, py::arg("euler_rad"), py::arg("P_att"),
        "1-sigma (N,3) of roll, pitch, yaw (rad) from the rows euler_rad (N,3) and the phi covariances P_att "
        "(N,3,3), e.g. cov_blocks[:, 2] (euler_covariance.hpp).");
  m.attr("IMU_COLS") = int(kImuCols);
  m.attr("GNSS_COLS") = int(kGnssCols);
  m.attr("MAG_COLS") = int(kMagCols);
}

}  // namespace insfusion::py_bind
