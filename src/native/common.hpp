// Shared by the extension's files: the Python pinocchio.Model reached from C++, and size checks.
#pragma once

#include <nanobind/nanobind.h>

#include <boost/python.hpp>

#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

#include <Eigen/Core>

#include <cstddef>
#include <string>
#include <vector>

namespace ocr_native {

namespace nb = nanobind;

// The model of a Python pinocchio.Model, through the Boost.Python converters of pinocchio's own
// bindings (the caller keeps the Python object alive).
inline pinocchio::Model &model_from_python(nb::handle obj) {
  namespace bp = boost::python;
  bp::object o{bp::handle<>(bp::borrowed(obj.ptr()))};
  bp::extract<pinocchio::Model &> get(o);
  if (!get.check())
    throw nb::type_error("expected a pinocchio.Model (of the pinocchio this extension was built "
                         "against)");
  return get();
}

inline void check_size(const char *name, std::size_t got, long want) {
  if (static_cast<long>(got) != want)
    throw nb::value_error((std::string(name) + " has " + std::to_string(got) + " entries, "
                           "expected " + std::to_string(want)).c_str());
}

// A parameter vector from Python, checked to have `size` entries (its name in the error).
inline Eigen::VectorXd as_vector(const std::vector<double> &x, long size, const char *name) {
  check_size(name, x.size(), size);
  return Eigen::Map<const Eigen::VectorXd>(x.data(), size);
}

// The classical RK4 loop of a period: `substeps` steps of h = dt / substeps, each
//   begin(s); rates(0); stage(1, 0, h/2); rates(1); stage(2, 1, h/2); rates(2);
//   stage(3, 2, h); rates(3); combine(h/6); end(s);
// with stage(to, from, c) forming y_to = y_0 + c k_from and combine(c) y_0 += c (k_0 + 2 k_1 +
// 2 k_2 + k_3). The plant (plant.hpp) and the sensitivity schemes (period.cpp) supply the
// blocks; the scalars are formed once, in this order, so every caller rounds alike.
template <class Begin, class Rates, class Stage, class Combine, class End>
inline void rk4_substeps(double dt, int substeps, Begin &&begin, Rates &&rates, Stage &&stage,
                         Combine &&combine, End &&end) {
  const double h = dt / substeps;
  const double half = 0.5 * h, full = h, sixth = h / 6.0;
  for (int s = 0; s < substeps; ++s) {
    begin(s);
    rates(0);
    stage(1, 0, half);
    rates(1);
    stage(2, 1, half);
    rates(2);
    stage(3, 2, full);
    rates(3);
    combine(sixth);
    end(s);
  }
}

void register_period(nb::module_ &m);

}  // namespace ocr_native
