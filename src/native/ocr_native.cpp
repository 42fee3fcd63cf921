// ocr._native: the compiled backend of ocr (issue 21).
//
// PlantRK4 advances the plant (Pinocchio's ABA under a torque held over the period, with joint
// friction and end stops when they are set) by
// one control period in `substeps` classical RK4 steps, in one call, writing into preallocated
// arrays. It is the C++ image of ocr.robots.dynamics.RK4 with ocr.robots.dynamics.forward_dynamics:
// the same stages, the same operations in the same order (compiled with -ffp-contract=off), and
// on models with continuous joints (nq != nv) the same tangent offsets from the substep's start
// mapped through pinocchio::integrate. It agrees with the Python plant to the last bit or so.
//
// Only signatures that libpinocchio_default instantiates are called: aba with
// Eigen::Ref<const VectorXd> arguments and integrate with plain VectorXd ones. Anything else
// instantiates Pinocchio's templates here (minutes and gigabytes per file).
//
// The model is the Python pinocchio.Model itself, reached through the Boost.Python converters
// that pinocchio's own bindings registered (boost::python::extract<pinocchio::Model&>); the
// extension keeps a reference to the Python object so the model outlives it.

#include "common.hpp"
#include "period.hpp"
#include "plant.hpp"

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#include <boost/python.hpp>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/multibody/data.hpp>
#include <pinocchio/multibody/model.hpp>

#include <cstddef>
#include <stdexcept>
#include <string>

namespace nb = nanobind;

using ocr_native::PlantRK4;

NB_MODULE(_native, m) {
  m.doc() = "ocr's compiled backend (see ocr.backend): the plant's RK4 period and the optimal "
            "controller's period, each in one call.";
  m.attr("PINOCCHIO_VERSION") = PINOCCHIO_VERSION;
  nb::class_<PlantRK4>(m, "PlantRK4")
      .def(nb::init<nb::object, int>(), nb::arg("model"), nb::arg("substeps"))
      .def("step", &PlantRK4::step, nb::arg("q"), nb::arg("v"), nb::arg("tau"), nb::arg("dt"),
           nb::arg("q_out"), nb::arg("v_out"),
           "Write (q, v) after dt with tau held into q_out, v_out.")
      .def("kernel", &PlantRK4::kernel, nb::arg("q"), nb::arg("v"), nb::arg("tau"),
           nb::arg("calls"), "Only `calls` ABA evaluations at (q, v, tau) (benchmarks).")
      .def("set_friction", &PlantRK4::set_friction, nb::arg("viscous"), nb::arg("coulomb"),
           nb::arg("v_eps"), "Joint friction inside every RK4 stage (ocr.sim.plant.Friction).")
      .def("set_stops", &PlantRK4::set_stops, nb::arg("iq"), nb::arg("iv"), nb::arg("lower"),
           nb::arg("upper"), nb::arg("stiffness"), nb::arg("damping"),
           "End stops on the listed joints (ocr.sim.plant.JointLimits).")
      .def_prop_ro("has_friction", &PlantRK4::has_friction)
      .def_prop_ro("has_stops", &PlantRK4::has_stops)
      .def_prop_ro("nq", &PlantRK4::nq)
      .def_prop_ro("nv", &PlantRK4::nv)
      .def_prop_ro("substeps", &PlantRK4::substeps);
  ocr_native::register_run(m);
  ocr_native::register_period(m);
  ocr_native::register_pid(m);
}
