// locomo._core: the C++ library seen from Python. std::invalid_argument → ValueError,
// std::runtime_error → RuntimeError (nanobind's default translation).
#include <nanobind/nanobind.h>

namespace nb = nanobind;
void bind_core(nb::module_& m);
void bind_multibody(nb::module_& m);
void bind_multibody_dynamics(nb::module_& m);
void bind_multibody_residuals(nb::module_& m);

NB_MODULE(_core, m) {
  m.doc() = "locomo C++ core";
  bind_core(m);
#ifdef LOCOMO_WITH_MULTIBODY
  bind_multibody(m);
  bind_multibody_dynamics(m);
  bind_multibody_residuals(m);
#endif
}
