// insfusion._core.run_batch and free_inertial: whole arrays, GIL released, inputs not copied.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include "convert.hpp"

namespace insfusion::py_bind {

namespace {

py::dict run_batch_py(const py::object& params_obj, const py::object& init_obj, const py::array& imu,
                      const py::array& gnss, const py::array& mag, const py::object& imu_increment_var) {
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
  const auto n = static_cast<py::ssize_t>(in.n_imu);
  py::array_t<double> nav({n, py::ssize_t(kNavCols)});
  py::array_t<double> std_dev({n, py::ssize_t(n_states)});
  py::array_t<double> extra({n, py::ssize_t(n_states - kBaseStates)});
  py::array_t<double> cov({n, py::ssize_t(3), py::ssize_t(3), py::ssize_t(3)});
  py::array_t<double> bias({n, py::ssize_t(kBiasCols)});
  py::array_t<double> innov({static_cast<py::ssize_t>(innovation_capacity(in)), py::ssize_t(kInnovationCols)});
  BatchOutputs out;
  out.nav = nav.mutable_data();
  out.std_dev = std_dev.mutable_data();
  out.cov_blocks = cov.mutable_data();
  out.bias = bias.mutable_data();
  out.innovations = innov.mutable_data();
  out.extra = extra.mutable_data();
  {
    py::gil_scoped_release release;
    run_batch(params, init, in, out);
  }
  py::dict result;
  result["nav"] = nav;
  result["std"] = std_dev;
  result["cov_blocks"] = cov;
  result["bias"] = bias;
  result["extra"] = extra;
  result["layout"] = layout_to_py(params.layout);
  result["innovations"] = innov[py::slice(0, static_cast<py::ssize_t>(out.n_innovations), 1)];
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

}  // namespace

void bind_batch(py::module_& m) {
  m.def("run_batch", &run_batch_py, py::arg("params"), py::arg("init"), py::arg("imu"), py::arg("gnss"),
        py::arg("mag"), py::arg("imu_increment_var") = py::none(),
        "Run the navigator over whole arrays (docs/algorithm.md §8-9); imu_increment_var (N,2) optional. "
        "Returns a dict: nav (N,10), std (N,n), cov_blocks (N,3,3,3), bias (N,6), extra (N,n-15: the "
        "optional blocks' estimates in layout order), innovations (R,10), layout (block offsets).");
  m.def("layout", [](const py::object& params) { return layout_to_py(params_from_py(params).layout); },
        py::arg("params"), "The state layout the parameters choose: {'size': n, block name: offset, ...}.");
  m.def("free_inertial", &free_inertial_py, py::arg("init"), py::arg("imu"),
        "Free inertial navigation over raw increments imu (N,7) from the initial state; (N,10) rows.");
  m.attr("IMU_COLS") = int(kImuCols);
  m.attr("GNSS_COLS") = int(kGnssCols);
  m.attr("MAG_COLS") = int(kMagCols);
}

}  // namespace insfusion::py_bind
