// PlantRK4: the nominal plant's control period (see ocr_native.cpp), shared by the module's
// binding there and the closed loop of run.cpp.
#pragma once

#include "common.hpp"

#include <nanobind/ndarray.h>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>

#include <cmath>
#include <vector>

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
    extra_ = Vector::Zero(nv_);
    applied_ = Vector::Zero(nv_);
  }

  int nq() const { return nq_; }
  int nv() const { return nv_; }
  int substeps() const { return substeps_; }
  bool has_friction() const { return friction_; }
  bool has_stops() const { return !stop_iq_.empty(); }

  // Joint friction τ_f = -viscous ⊙ v - coulomb ⊙ tanh(v / v_eps) inside every RK4 stage (the
  // image of ocr.sim.plant.Friction.torque), viscous and coulomb of shape (nv,).
  void set_friction(In viscous, In coulomb, double v_eps) {
    check_size("viscous", viscous.shape(0), nv_);
    check_size("coulomb", coulomb.shape(0), nv_);
    if (!(v_eps > 0)) throw nb::value_error("friction v_eps must be > 0");
    viscous_ = Eigen::Map<const Vector>(viscous.data(), nv_);
    coulomb_ = Eigen::Map<const Vector>(coulomb.data(), nv_);
    v_eps_ = v_eps;
    friction_ = true;
  }

  // End stops (the image of ocr.sim.plant.JointLimits.torque_function): on the joints whose
  // configuration index is iq[i] and velocity index iv[i], τ = -stiffness (q - upper) -
  // damping v above `upper`, likewise below `lower`, zero between.
  void set_stops(nb::ndarray<const long long, nb::ndim<1>, nb::c_contig, nb::device::cpu> iq,
                 nb::ndarray<const long long, nb::ndim<1>, nb::c_contig, nb::device::cpu> iv,
                 In lower, In upper, double stiffness, double damping) {
    const std::size_t n = iq.shape(0);
    if (iv.shape(0) != n || lower.shape(0) != n || upper.shape(0) != n)
      throw nb::value_error("end stops: iq, iv, lower and upper must have one entry per joint");
    stop_iq_.assign(iq.data(), iq.data() + n);
    stop_iv_.assign(iv.data(), iv.data() + n);
    for (std::size_t i = 0; i < n; ++i)
      if (stop_iq_[i] < 0 || stop_iq_[i] >= nq_ || stop_iv_[i] < 0 || stop_iv_[i] >= nv_)
        throw nb::value_error("end stops: a joint index is outside the model");
    lower_.assign(lower.data(), lower.data() + n);
    upper_.assign(upper.data(), upper.data() + n);
    stiffness_ = stiffness;
    damping_ = damping;
  }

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
    if (!friction_ && stop_iq_.empty()) {
      a_[i] = pinocchio::aba(model_, data_, CRef(q), CRef(v_[i]), CRef(tau_),
                             pinocchio::Convention::LOCAL);
      return;
    }
    joint_torques(q, v_[i]);
    for (int j = 0; j < nv_; ++j) applied_[j] = tau_[j] + extra_[j];  // tau + extra(q, v)
    a_[i] = pinocchio::aba(model_, data_, CRef(q), CRef(v_[i]), CRef(applied_),
                           pinocchio::Convention::LOCAL);
  }

  // extra_ = friction(v) + stops(q, v), in the Python plant's order.
  void joint_torques(const Vector &q, const Vector &v) {
    for (int j = 0; j < nv_; ++j)
      extra_[j] = friction_ ? -viscous_[j] * v[j] - coulomb_[j] * std::tanh(v[j] / v_eps_) : 0.0;
    for (std::size_t i = 0; i < stop_iq_.size(); ++i) {
      const double qs = q[stop_iq_[i]], vs = v[stop_iv_[i]];
      const double over = qs > upper_[i] ? -stiffness_ * (qs - upper_[i]) - damping_ * vs : 0.0;
      const double under = qs < lower_[i] ? -stiffness_ * (qs - lower_[i]) - damping_ * vs : 0.0;
      extra_[stop_iv_[i]] = extra_[stop_iv_[i]] + (over + under);
    }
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
  Vector q0_, qs_, tau_, extra_, applied_;
  bool friction_ = false;
  Vector viscous_, coulomb_;
  double v_eps_ = 1e-3, stiffness_ = 0.0, damping_ = 0.0;
  std::vector<long long> stop_iq_, stop_iv_;
  std::vector<double> lower_, upper_;
};


}  // namespace ocr_native
