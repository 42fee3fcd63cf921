// ocr._native: the compiled backend of ocr (issue 21).
//
// PlantRK4 advances the nominal plant (Pinocchio's ABA under a torque held over the period) by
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

namespace {

using Vector = Eigen::VectorXd;
using CRef = Eigen::Ref<const Vector>;
using In = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

using ocr_native::check_size;
using ocr_native::model_from_python;

class PlantRK4 {
public:
  PlantRK4(nb::object model, int substeps)
      : owner_(model), model_(model_from_python(model)), data_(model_), substeps_(substeps) {
    if (substeps < 1) throw nb::value_error("substeps must be >= 1");
    nq_ = model_.nq;
    nv_ = model_.nv;
    flat_ = nq_ == nv_;
    for (int i = 0; i < 4; ++i) {
      x_[i] = Vector::Zero(nv_);
      v_[i] = Vector::Zero(nv_);
      a_[i] = Vector::Zero(nv_);
    }
    q0_ = Vector::Zero(nq_);
    qs_ = Vector::Zero(nq_);
    tau_ = Vector::Zero(nv_);
  }

  int nq() const { return nq_; }
  int nv() const { return nv_; }
  int substeps() const { return substeps_; }

  // (q, v) after dt with tau held, written into q_out (nq,) and v_out (nv,).
  void step(In q, In v, In tau, double dt, Out q_out, Out v_out) {
    check_size("q", q.shape(0), nq_);
    check_size("v", v.shape(0), nv_);
    check_size("tau", tau.shape(0), nv_);
    check_size("q_out", q_out.shape(0), nq_);
    check_size("v_out", v_out.shape(0), nv_);
    const double *qp = q.data(), *vp = v.data(), *tp = tau.data();
    for (int j = 0; j < nv_; ++j) tau_[j] = tp[j];
    if (flat_)
      for (int j = 0; j < nv_; ++j) x_[0][j] = qp[j];
    else
      for (int j = 0; j < nq_; ++j) q0_[j] = qp[j];
    for (int j = 0; j < nv_; ++j) v_[0][j] = vp[j];
    advance(dt);
    double *qo = q_out.data(), *vo = v_out.data();
    if (flat_)
      for (int j = 0; j < nv_; ++j) qo[j] = x_[0][j];
    else
      for (int j = 0; j < nq_; ++j) qo[j] = q0_[j];
    for (int j = 0; j < nv_; ++j) vo[j] = v_[0][j];
  }

  // The period's Pinocchio calls alone, for the benchmark's lower bound: `calls` ABA evaluations
  // at (q, v, tau) from C++.
  void kernel(In q, In v, In tau, int calls) {
    check_size("q", q.shape(0), nq_);
    check_size("v", v.shape(0), nv_);
    check_size("tau", tau.shape(0), nv_);
    const Eigen::Map<const Vector> qm(q.data(), nq_), vm(v.data(), nv_), tm(tau.data(), nv_);
    const CRef qr(qm), vr(vm), tr(tm);
    for (int i = 0; i < calls; ++i)
      pinocchio::aba(model_, data_, qr, vr, tr, pinocchio::Convention::LOCAL);
  }

private:
  // The configuration of stage i: x_i itself (flat), the start (i = 0), or start (+) x_i.
  const Vector &stage_q(int i) {
    if (flat_) return x_[i];
    if (i == 0) return q0_;
    pinocchio::integrate(model_, q0_, x_[i], qs_);
    return qs_;
  }

  void rates(int i) {
    const Vector &q = stage_q(i);
    a_[i] = pinocchio::aba(model_, data_, CRef(q), CRef(v_[i]), CRef(tau_),
                           pinocchio::Convention::LOCAL);
  }

  // y_to = y_0 + s * k_from, blockwise: x_to = x_0 + s v_from, v_to = v_0 + s a_from.
  void stage(int to, int from, double s) {
    for (int j = 0; j < nv_; ++j) {
      x_[to][j] = x_[0][j] + s * v_[from][j];
      v_[to][j] = v_[0][j] + s * a_[from][j];
    }
  }

  void advance(double dt) {
    const double h = dt / substeps_;
    const double half = 0.5 * h, full = h, sixth = h / 6.0;
    for (int s = 0; s < substeps_; ++s) {
      if (!flat_) x_[0].setZero();
      rates(0);
      stage(1, 0, half);
      rates(1);
      stage(2, 1, half);
      rates(2);
      stage(3, 2, full);
      rates(3);
      // y + h/6 (k1 + 2 k2 + 2 k3 + k4), summed left to right as in the Python RK4.
      for (int j = 0; j < nv_; ++j) {
        double t = v_[0][j] + 2.0 * v_[1][j];
        t = t + 2.0 * v_[2][j];
        t = t + v_[3][j];
        double u = a_[0][j] + 2.0 * a_[1][j];
        u = u + 2.0 * a_[2][j];
        u = u + a_[3][j];
        x_[0][j] = x_[0][j] + sixth * t;
        v_[0][j] = v_[0][j] + sixth * u;
      }
      if (!flat_) {
        pinocchio::integrate(model_, q0_, x_[0], qs_);
        q0_ = qs_;
      }
    }
  }

  nb::object owner_;  // the Python model, kept alive
  pinocchio::Model &model_;
  pinocchio::Data data_;
  int substeps_, nq_ = 0, nv_ = 0;
  bool flat_ = true;
  Vector x_[4], v_[4], a_[4];
  Vector q0_, qs_, tau_;
};

}  // namespace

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
      .def_prop_ro("nq", &PlantRK4::nq)
      .def_prop_ro("nv", &PlantRK4::nv)
      .def_prop_ro("substeps", &PlantRK4::substeps);
  ocr_native::register_period(m);
}
