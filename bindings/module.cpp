// locomo._core: the C++ library seen from Python. std::invalid_argument → ValueError,
// std::runtime_error → RuntimeError (nanobind's default translation).
#include <nanobind/nanobind.h>

namespace nb = nanobind;
void bind_core(nb::module_& m);
void bind_centroidal(nb::module_& m);
void bind_multibody(nb::module_& m);
void bind_multibody_dynamics(nb::module_& m);
void bind_multibody_residuals(nb::module_& m);

namespace {

thread_local bool in_constructor_fallback = false;

/// The last __init__ overload of every class: when no constructor takes the arguments (nanobind tried
/// them all, with implicit conversions), lists of numbers are retried as arrays and otherwise a
/// TypeError names the argument and the expected type (locomo._arguments.constructor_call). While it
/// re-dispatches, it declines (next_overload), so the real overloads keep both of nanobind's passes.
void constructor_fallback(nb::handle self, nb::args args, nb::kwargs kwargs) {
  if (in_constructor_fallback) throw nb::next_overload();
  in_constructor_fallback = true;
  struct Reset {
    ~Reset() { in_constructor_fallback = false; }
  } reset;
  nb::handle type((PyObject*)Py_TYPE(self.ptr()));
  nb::module_::import_("locomo._arguments").attr("constructor_call")(type, self, args, kwargs);
}

void add_constructor_fallbacks(nb::module_& m) {
  nb::dict names = nb::borrow<nb::dict>(m.attr("__dict__"));
  for (auto [name, value] : names) {
    if (!nb::type_check(value)) continue;
    nb::dict own = nb::borrow<nb::dict>(value.attr("__dict__"));
    if (!own.contains("__init__")) continue;  // abstract bases: "no constructor defined"
    // appended to the class's __init__ overloads (nanobind chains a def of an existing name in its scope)
    nb::cpp_function_def(&constructor_fallback, nb::scope(value), nb::name("__init__"), nb::is_method());
  }
}

}  // namespace

NB_MODULE(_core, m) {
  m.doc() = "locomo C++ core";
  bind_core(m);
  bind_centroidal(m);
#ifdef LOCOMO_WITH_MULTIBODY
  bind_multibody(m);
  bind_multibody_dynamics(m);
  bind_multibody_residuals(m);
#endif
  add_constructor_fallbacks(m);
}
