// PlantRK4: the nominal plant's control period (see ocr_native.cpp), shared by the module's
// binding there and the closed loop of run.cpp.
#pragma once

#include "common.hpp"

#include <nanobind/ndarray.h>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>

namespace ocr_native {


namespace plant_detail {
using Vector = Eigen::VectorXd;
using CRef = Eigen::Ref<const Vector>;
using In = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
}  // namespace plant_detail

class PlantRK4 {
  using Vector = plant_detail::Vector;
  using CRef = plant_detail::CRef;
  using In = plant_detail::In;
  using Out = plant_detail::Out;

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
    advance(q.data(), v.data(), tau.data(), dt, q_out.data(), v_out.data());
  }

  // step() on raw arrays (q_out may alias q, v_out v).
  void advance(const double *qp, const double *vp, const double *tp, double dt, double *qo,
               double *vo) {
    for (int j = 0; j < nv_; ++j) tau_[j] = tp[j];
    if (flat_)
      for (int j = 0; j < nv_; ++j) x_[0][j] = qp[j];
    else
      for (int j = 0; j < nq_; ++j) q0_[j] = qp[j];
    for (int j = 0; j < nv_; ++j) v_[0][j] = vp[j];
    integrate(dt);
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

  void integrate(double dt) {
    rk4_substeps(
        dt, substeps_, [this](int) { if (!flat_) x_[0].setZero(); },
        [this](int i) { rates(i); }, [this](int to, int from, double c) { stage(to, from, c); },
        [this](double sixth) {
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
        },
        [this](int) {
          if (!flat_) {
            pinocchio::integrate(model_, q0_, x_[0], qs_);
            q0_ = qs_;
          }
        });
  }

  nb::object owner_;  // the Python model, kept alive
  pinocchio::Model &model_;
  pinocchio::Data data_;
  int substeps_, nq_ = 0, nv_ = 0;
  bool flat_ = true;
  Vector x_[4], v_[4], a_[4];
  Vector q0_, qs_, tau_;
};


}  // namespace ocr_native
