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

// A Cartesian PID gain from Python: `size` entries (a diagonal, which the periods apply entry
// by entry, as before full matrices) or size * size (a full matrix, row-major: numpy's
// flattening). `matrix` holds either as a matrix, for a period whose gains are not all
// diagonal.
struct Gain {
  bool full = false;
  Eigen::VectorXd diagonal;
  Eigen::MatrixXd matrix;
};

inline Gain as_gain(const std::vector<double> &x, long size, const char *name) {
  Gain g;
  if (static_cast<long>(x.size()) == size * size && size > 1) {
    g.full = true;
    g.matrix = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic,
                                              Eigen::RowMajor>>(x.data(), size, size);
    g.diagonal = g.matrix.diagonal();
    return g;
  }
  g.diagonal = as_vector(x, size, name);
  g.matrix = g.diagonal.asDiagonal();
  return g;
}

// F = K_p e + K_d ė + K_i z: the matrices' products when `full`, else entry by entry.
template <class Out, class E, class D, class Z>
inline void pid_force(const Gain &kp, const Gain &kd, const Gain &ki, bool full, const E &e,
                      const D &edot, const Z &z, Out &&force) {
  if (full) {
    force.noalias() = kp.matrix * e;
    force.noalias() += kd.matrix * edot;
    force.noalias() += ki.matrix * z;
  } else {
    force = (kp.diagonal.cwiseProduct(e) + kd.diagonal.cwiseProduct(edot)) +
            ki.diagonal.cwiseProduct(z);
  }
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
