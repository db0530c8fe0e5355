// Conversions between the Python objects of insfusion.params and the C++ structs, with
// errors that name the field and what was expected.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <string>

#include "insfusion/batch.hpp"
#include "insfusion/navigator.hpp"

namespace insfusion::py_bind {

namespace py = pybind11;

double get_number(const py::handle& obj, const char* name);
Vec3 get_vec3(const py::handle& obj, const char* name);
bool get_bool(const py::handle& obj, const char* name);
FilterParams params_from_py(const py::handle& obj);
/// The initial state for the layout; P0 must be n x n for it.
InitialState initial_from_py(const py::handle& obj, const LayoutFlags& layout);
/// {"size": n, "pos": 0, "vel": 3, ..., "mag_bias": 15, ...}: the blocks present and their offsets.
py::dict layout_to_py(const LayoutFlags& flags);

/// A (rows, cols) C-contiguous float64 array taken without copying; anything else is a ValueError.
const double* checked_rows(const py::array& a, const char* name, py::ssize_t cols, std::size_t& rows);

py::array_t<double> vec3_to_py(const Vec3& v);

}  // namespace insfusion::py_bind
