// The compiled core of insfusion: one module, one binding file per concept.
#include <pybind11/pybind11.h>

namespace insfusion::py_bind {
void bind_batch(pybind11::module_& m);
void bind_navigator(pybind11::module_& m);
void bind_sample_navigator(pybind11::module_& m);
void bind_functions(pybind11::module_& m);
}  // namespace insfusion::py_bind

PYBIND11_MODULE(_core, m) {
  m.doc() = "insfusion C++ core: strapdown INS and error-state EKF, 15 to 27 states (docs/algorithm.md)";
  insfusion::py_bind::bind_batch(m);
  insfusion::py_bind::bind_navigator(m);
  insfusion::py_bind::bind_sample_navigator(m);   // after its base, Navigator
  insfusion::py_bind::bind_functions(m);
}
