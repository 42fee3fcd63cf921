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

void register_period(nb::module_ &m);

}  // namespace ocr_native
