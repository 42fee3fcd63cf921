// OptimalPeriod: the C++ image of ocr.control.period.optimal_period for the configurations that
// ocr.control.compiled lists (a position, orientation or pose task on any subset of its axes,
// task_kinematics.hpp; both update rules with their clamp, gravity feed-forward, the null-space
// posture and limit terms with either metric, the closed-loop or reduced sensitivity, the RK4
// scheme or a cheaper one, set_scheme): one call per control period, writing into preallocated arrays.
//
// The operations follow the Python period's: the task kinematics of ocr.kinematics.tasks
// (task_kinematics.cpp: e, edot, J = -de/dq, N = -d(edot)/dq, H[c, k, i] = dJ[i, c]/dq_k, from
// the world-aligned frame Jacobian; the target as that file's two flat arrays), the PID force,
// saturation, the cost gradient, D, the update (ocr.control.updates), and the sensitivity RK4
// of ocr.control.sensitivity (4 computeABADerivatives per substep, the stages of
// ocr.robots.dynamics.RK4). Products are Eigen's, not BLAS's: the results agree with Python's
// to rounding (the tests hold them to 1e-12 relative), not to the bit.
//
// Only signatures that libpinocchio_default instantiates are called (Eigen::Ref arguments):
// computeJointJacobians, updateFramePlacement, getFrameJacobian (Matrix6x), computeABADerivatives,
// computeGeneralizedGravity(Derivatives), integrate, difference and dDifference (VectorXd).
//
// Layout of the flat arrays (row-major matrices, as numpy's C order), with c the decision's size:
//   state:   decision (c) | S_q (n, c) | S_v (n, c) | S_z (m, c) | z (m)
//   signals: e (m) | edot (m) | F (m) | tau_c (n) | tau_o (n) | tau (n) | cost (1) | dI/du (c)
// step() returns 0, or 1 (a non-finite torque or sensitivity at the sample) or 2 (|tau_o| past
// max_tau_o after the update): the Python side then reruns the Python period, which raises the
// library's own error.

#include "common.hpp"
#include "period.hpp"
#include "task_kinematics.hpp"

#include <nanobind/ndarray.h>
#include <nanobind/stl/vector.h>

#include <pinocchio/algorithm/aba-derivatives.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include <Eigen/LU>

#include <algorithm>
#include <cmath>
#include <vector>

namespace ocr_native {

namespace {

using Vector = Eigen::VectorXd;
using Matrix = Eigen::MatrixXd;
using RowMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using CRef = Eigen::Ref<const Vector>;
using MRef = Eigen::Ref<Matrix, 0, Eigen::OuterStride<>>;
using In = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using BoolOut = nb::ndarray<bool, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Map = Eigen::Map<Vector>;
using CMap = Eigen::Map<const Vector>;
using RMap = Eigen::Map<RowMatrix>;
using CRMap = Eigen::Map<const RowMatrix>;

bool finite(const double *x, long size) {
  for (long i = 0; i < size; ++i)
    if (!std::isfinite(x[i])) return false;
  return true;
}

}  // namespace

class OptimalPeriod : public ControlPeriod {
public:
  // vectors: kp, kd, ki, integral_limit (empty: none), alpha, cost_weight (K), k_o, step_scale,
  // tau_max, joint_damping; scalars: sample_time, max_tau_o, time_constant, lm_damping.
  OptimalPeriod(nb::object model, long frame_id, std::vector<int> axes, bool task_force,
                std::vector<std::vector<double>> vectors, std::vector<double> scalars,
                bool clamp, bool freeze, bool closed_loop, bool ramp, bool gravity, int substeps)
      : owner_(model), model_(model_from_python(model)), data_(model_), sens_(model_),
        grav_(model_), frame_(static_cast<pinocchio::FrameIndex>(frame_id)), axes_(axes),
        task_force_(task_force), clamp_(clamp), freeze_(freeze), closed_loop_(closed_loop),
        ramp_(ramp), gravity_(gravity), substeps_(substeps) {
    n_ = model_.nv;
    nq_ = model_.nq;
    m_ = static_cast<long>(axes_.size());
    c_ = task_force_ ? m_ : n_;
    flat_ = nq_ == n_;
    if (frame_id < 0 || frame_id >= static_cast<long>(model_.nframes))
      throw nb::value_error("frame_id out of range");
    if (m_ > 6) throw nb::value_error("a task has at most 6 axes");
    check_task_axes(TaskKind::pose, axes_);  // any codes 0-5; set_task checks them per kind
    if (substeps < 1) throw nb::value_error("substeps must be >= 1");
    check_size("vectors", vectors.size(), 10);
    check_size("scalars", scalars.size(), 4);
    kp_ = as_gain(vectors[0], m_, "kp");
    kd_ = as_gain(vectors[1], m_, "kd");
    ki_ = as_gain(vectors[2], m_, "ki");
    full_ = kp_.full || kd_.full || ki_.full;
    limited_ = !vectors[3].empty();
    if (limited_) limit_ = as_vector(vectors[3], m_, "integral_limit");
    alpha_ = as_vector(vectors[4], m_, "alpha");
    cost_ = as_vector(vectors[5], m_, "cost_weight");
    k_o_ = as_vector(vectors[6], m_, "k_o");
    step_scale_ = as_vector(vectors[7], n_, "step_scale");
    bound_ = as_vector(vectors[8], n_, "tau_max");
    damping_ = as_vector(vectors[9], n_, "joint_damping");
    damped_ = (damping_.array() != 0.0).any();
    ts_ = scalars[0];
    max_tau_o_ = scalars[1];
    tc_ = scalars[2];
    lm_ = scalars[3];
    state_size_ = c_ + 2 * n_ * c_ + m_ * c_ + m_;
    signal_size_ = 3 * m_ + 3 * n_ + 1 + c_;
    jac6_ = Matrix::Zero(6, n_);
    J_ = Matrix::Zero(m_, n_);
    N_ = Matrix::Zero(m_, n_);
    H_.assign(static_cast<std::size_t>(n_ * n_ * m_), 0.0);
    tq_ = Matrix::Zero(n_, n_);
    tv_ = Matrix::Zero(n_, n_);
    dg_ = Matrix::Zero(n_, n_);
    d_ = RowMatrix::Zero(n_, c_);
    for (int i = 0; i < 4; ++i) {
      x_[i] = Vector::Zero(n_);
      v_[i] = Vector::Zero(n_);
      a_[i] = Vector::Zero(n_);
      xe_[i] = RowMatrix::Zero(n_, c_);
      ve_[i] = RowMatrix::Zero(n_, c_);
      ae_[i] = RowMatrix::Zero(n_, c_);
    }
    q0_ = Vector::Zero(nq_);
    qs_ = Vector::Zero(nq_);
    tau_ = Vector::Zero(n_);
    minv_ = Matrix::Zero(n_, n_);
  }

  // The null-space term's fixed gains (ocr.control.nullspace.NullSpaceTerm): K_n, B_n (n,) and
  // the barrier's joints (idx_q, idx_v as doubles), limits, bands, stiffnesses and dampings
  // (one each).
  void set_null(std::vector<double> stiffness, std::vector<double> damping,
                std::vector<double> iq, std::vector<double> iv, std::vector<double> lo,
                std::vector<double> hi, std::vector<double> band, std::vector<double> kl,
                std::vector<double> cl, double damper_band, double hold) {
    kn_ = as_vector(stiffness, n_, "null stiffness");
    bn_ = as_vector(damping, n_, "null damping");
    const long b = static_cast<long>(iq.size());
    check_size("idx_v", iv.size(), b);
    lo_ = as_vector(lo, b, "lower");
    hi_ = as_vector(hi, b, "upper");
    band_ = as_vector(band, b, "band");
    kl_ = as_vector(kl, b, "limit stiffness");
    cl_ = as_vector(cl, b, "limit damping");
    damper_band_ = damper_band;
    hold_ = hold;
    iq_.assign(iq.begin(), iq.end());
    iv_.assign(iv.begin(), iv.end());
    for (long j = 0; j < b; ++j)
      if (iq_[j] < 0 || iq_[j] >= nq_ || iv_[j] < 0 || iv_[j] >= n_)
        throw nb::value_error("a bounded joint's index is out of range");
    null_ = true;
    taun_ = Vector::Zero(n_);
    tqn_ = Matrix::Zero(n_, n_);
    tvn_ = Matrix::Zero(n_, n_);
    dd_ = -Matrix::Identity(n_, n_);
    qv_ = Vector::Zero(nq_);
    dq_ = Vector::Zero(n_);
    rest_ = Vector::Zero(nq_);
  }

  // The rest posture (nq,), the metric W (n * n, row-major; empty: identity) and eps.
  void set_rest(std::vector<double> q_rest, std::vector<double> metric, double eps) {
    if (!null_) throw nb::value_error("set_null first");
    rest_ = as_vector(q_rest, nq_, "q_rest");
    inertia_ = !metric.empty();
    if (inertia_) {
      check_size("metric", metric.size(), n_ * n_);
      metric_ = Eigen::Map<const RowMatrix>(metric.data(), n_, n_);
    }
    eps_ = eps;
  }

  // The task's kind (task_kinematics.hpp: 0 position, 1 orientation, 2 pose) and the metres
  // per unit W of its axes for the Gauss-Newton step (empty: W = I).
  void set_task(int kind, std::vector<double> weights) {
    if (kind < 0 || kind > 2) throw nb::value_error("task kind: 0 position, 1 orientation, 2 pose");
    check_task_axes(static_cast<TaskKind>(kind), axes_);
    kind_ = static_cast<TaskKind>(kind);
    weighted_ = !weights.empty();
    if (weighted_) weights_ = as_vector(weights, m_, "weights");
  }

  // The sensitivity scheme (ocr.control.sensitivity.SCHEMES): 0 rk4, 1 heun, 2 rk4-frozen,
  // 3 euler.
  void set_scheme(int scheme) {
    if (scheme < kRK4 || scheme > kEuler)
      throw nb::value_error("sensitivity scheme: 0 rk4, 1 heun, 2 rk4-frozen, 3 euler");
    scheme_ = scheme;
    g_ = RowMatrix::Zero(n_, c_);
  }

  long state_size() const override { return state_size_; }
  long signal_size() const override { return signal_size_; }
  long columns() const { return c_; }

  int step(In q, In v, In x_d, In xd_d, In state, long samples, Out next, Out signals,
           BoolOut saturated) {
    check_size("q", q.shape(0), nq_);
    check_size("v", v.shape(0), n_);
    if (kind_ == TaskKind::position && axes_.back() > 2)
      throw nb::value_error("rotational axes: call set_task with the task's kind first");
    check_size("target x", x_d.shape(0), target_value_size(kind_, m_));
    check_size("target xd", xd_d.shape(0), target_rate_size(kind_, m_));
    check_size("state", state.shape(0), state_size_);
    check_size("next", next.shape(0), state_size_);
    check_size("signals", signals.shape(0), signal_size_);
    check_size("saturated", saturated.shape(0), n_);
    return advance(q.data(), v.data(), x_d.data(), xd_d.data(), state.data(), samples,
                   next.data(), signals.data(), saturated.data());
  }

  // step() on raw arrays of the sizes it checks (the closed loop of run.cpp calls this).
  int advance(const double *qp, const double *vp, const double *xp, const double *xdp,
              const double *st, long samples, double *nx, double *sg, bool *sat) override {
    const long n = n_, m = m_, c = c_;
    const CMap qm(qp, nq_), vm(vp, n);
    const CMap u(st, c);
    const CRMap s_q(st + c, n, c), s_v(st + c + n * c, n, c), s_z(st + c + 2 * n * c, m, c);
    const CMap z(st + c + 2 * n * c + m * c, m);
    Map e(sg, m), edot(sg + m, m), force(sg + 2 * m, m), tau_c(sg + 3 * m, n),
        tau_o(sg + 3 * m + n, n), tau(sg + 3 * m + 2 * n, n), gradient(sg + 3 * m + 3 * n + 1, c);
    double &cost = sg[3 * m + 3 * n];

    kinematics(qm, vm, xp, xdp, e, edot);
    const Matrix &J = J_, &N = N_;
    pid_force(kp_, kd_, ki_, full_, e, edot, z, force);
    tau_c.noalias() = J.transpose() * force;
    if (full_) {
      tq_.noalias() = -(J.transpose() * (kp_.matrix * J + kd_.matrix * N));
      tv_.noalias() = -(J.transpose() * (kd_.matrix * J));
    } else {  // the diagonal gains' expressions, as before full matrices
      tq_.noalias() = -(J.transpose() * (kp_.diagonal.asDiagonal() * J +
                                         kd_.diagonal.asDiagonal() * N));
      tv_.noalias() = -(J.transpose() * (kd_.diagonal.asDiagonal() * J));
    }
    if (damped_) {
      tau_c -= damping_.cwiseProduct(vm);
      tv_.diagonal() -= damping_;
    }
    if (gravity_) {
      dg_.setZero();  // the derivatives are accumulated
      pinocchio::computeGeneralizedGravityDerivatives(model_, grav_, CRef(qm), MRef(dg_));
      const Vector &g = pinocchio::computeGeneralizedGravity(model_, grav_, CRef(qm));
      tau_c += g;
      tq_ += dg_;
    }
    if (null_) {
      nullspace(qm, vm, J);
      tau_c += taun_;
      tq_ += tqn_;
      tv_ += tvn_;
    }
    if (task_force_) {
      tau_o.noalias() = J.transpose() * u;
      add_hessian_product(force + u, tq_);
    } else {
      tau_o = u;
      add_hessian_product(force, tq_);
    }
    for (long j = 0; j < n; ++j) {
      const double pre = tau_c[j] + tau_o[j];
      sat[j] = std::abs(pre) >= bound_[j];
      tau[j] = std::min(std::max(pre, -bound_[j]), bound_[j]);
    }
    if (!finite(tau.data(), n) || !finite(tau_o.data(), n) || !finite(st + c, 2 * n * c))
      return 1;

    const Vector w = alpha_.cwiseProduct(e) + edot;
    const Vector kw = cost_.cwiseProduct(w);
    RowMatrix dw = (alpha_.asDiagonal() * J + N) * s_q;  // G = -dw/du, (m, c)
    dw.noalias() += J * s_v;
    gradient.noalias() = -(dw.transpose() * kw);
    cost = 0.5 * w.dot(kw);
    if (task_force_)
      d_ = J.transpose();
    else
      d_.setIdentity();
    if (closed_loop_) {
      d_.noalias() += tq_ * s_q;
      d_.noalias() += tv_ * s_v;
      if (full_)
        d_.noalias() += J.transpose() * (ki_.matrix * s_z);
      else
        d_.noalias() += J.transpose() * (ki_.diagonal.asDiagonal() * s_z);
    }
    for (long j = 0; j < n; ++j)
      if (sat[j]) d_.row(j).setZero();

    Map u1(nx, c), z1(nx + c + 2 * n * c + m * c, m);
    RMap s_q1(nx + c, n, c), s_v1(nx + c + n * c, n, c), s_z1(nx + c + 2 * n * c, m, c);
    z1 = z + ts_ * e;
    s_z1 = s_z - ts_ * (J * s_q);
    if (limited_)
      for (long i = 0; i < m; ++i) {
        if (!(std::abs(z1[i]) < limit_[i])) s_z1.row(i).setZero();
        z1[i] = std::min(std::max(z1[i], -limit_[i]), limit_[i]);
      }
    if (freeze_) {
      u1 = u;
    } else if (!update(samples, J, dw, w, gradient, u, u1)) {
      return 2;
    }
    propagate(qm, vm, tau, s_q, s_v, s_q1, s_v1);
    return 0;
  }

  // The period's Pinocchio calls alone, from C++ (the benchmark's bound): the task kinematics,
  // gravity with its derivatives when on, and the scheme's computeABADerivatives at (q, v, tau)
  // (4 x substeps for RK4, 2 x for Heun, 1 x for Euler, 1 for the frozen RK4).
  void kernel(In q, In v, In tau, int repeats) {
    check_size("q", q.shape(0), nq_);
    check_size("v", v.shape(0), n_);
    check_size("tau", tau.shape(0), n_);
    const CMap qm(q.data(), nq_), vm(v.data(), n_), tm(tau.data(), n_);
    for (int r = 0; r < repeats; ++r) {
      pinocchio::computeJointJacobians(model_, data_, CRef(qm));
      pinocchio::updateFramePlacement(model_, data_, frame_);
      pinocchio::getFrameJacobian(model_, data_, frame_, pinocchio::LOCAL_WORLD_ALIGNED, jac6_);
      if (gravity_) {
        pinocchio::computeGeneralizedGravityDerivatives(model_, grav_, CRef(qm), MRef(dg_));
        pinocchio::computeGeneralizedGravity(model_, grav_, CRef(qm));
      }
      for (int i = 0; i < derivative_calls(); ++i)
        pinocchio::computeABADerivatives(model_, sens_, CRef(qm), CRef(vm), CRef(tm));
    }
  }

private:
  // e, edot, J, N and H of the task at (q, v) against the target (task_kinematics.hpp).
  void kinematics(const CMap &q, const CMap &v, const double *target, const double *rate,
                  Map &e, Map &edot) {
    pinocchio::computeJointJacobians(model_, data_, CRef(q));
    const pinocchio::SE3 &placement = pinocchio::updateFramePlacement(model_, data_, frame_);
    jac6_.setZero();
    pinocchio::getFrameJacobian(model_, data_, frame_, pinocchio::LOCAL_WORLD_ALIGNED, jac6_);
    const FrameKinematics frame{jac6_, placement.translation(), placement.rotation()};
    TaskTerms out{e.data(), edot.data(), J_, N_, H_};
    task_terms(kind_, frame, axes_, CRef(v), target, rate, out);
  }

  // tau_n, T_q and T_v of the null-space posture and limit terms (NullSpaceTerm.evaluate).
  void nullspace(const CMap &q, const CMap &v, const Matrix &J) {
    const long n = n_, m = m_;
    const Matrix jw = inertia_ ? Matrix(J * metric_) : J;
    Matrix a = jw * J.transpose();
    a.diagonal().array() += eps_;
    const Matrix ainvj = a.partialPivLu().solve(J);  // A^-1 J, (m, n)
    Matrix proj = -(ainvj.transpose() * jw);
    proj.diagonal().array() += 1.0;  // P = I - (A^-1 J)^T J W
    if (flat_) {
      dq_ = rest_ - q;
    } else {
      qv_ = q;
      pinocchio::difference(model_, qv_, rest_, dq_);
      dd_.setZero();
      pinocchio::dDifference(model_, qv_, rest_, dd_, pinocchio::ARG0);
    }
    Vector ul = Vector::Zero(n), dul = Vector::Zero(n), cl = Vector::Zero(n),
           dcl = Vector::Zero(n);  // barrier torque and stiffness, its damper and d(damper)/dq
    for (std::size_t j = 0; j < iq_.size(); ++j) {
      const double qs = q[iq_[j]], band = band_[j], k = kl_[j], c = cl_[j], floor = 0.01 * band;
      const double margins[2] = {qs - lo_[j], hi_[j] - qs}, signs[2] = {1.0, -1.0};
      for (int side = 0; side < 2; ++side) {
        const double s = margins[side];
        if (!(s < band)) continue;
        const double sc = std::max(s, floor);
        ul[iv_[j]] += signs[side] * k * (band * band / sc - band);
        if (s > floor) dul[iv_[j]] += -k * (band * band) / (sc * sc);
        const double inner = damper_band_ * band;  // the damper's band, and its hold
        if (!(s < inner) || !(signs[side] * v[iv_[j]] < 0.0)) continue;  // approaching only
        const double hold = hold_ * band, sd = std::max(s, hold);
        cl[iv_[j]] += c * (inner / sd - 1.0);
        if (s > hold) dcl[iv_[j]] += -signs[side] * c * inner / (sd * sd);
      }
    }
    const Vector damp = bn_ + cl;
    const Vector u = (kn_.cwiseProduct(dq_) - damp.cwiseProduct(v)) + ul;
    taun_.noalias() = proj * u;
    const Vector wu = inertia_ ? Vector(metric_ * u) : u;
    const Vector wtau = inertia_ ? Vector(metric_ * taun_) : taun_;
    const Vector y = ainvj * wu;
    Matrix hy(n, n), htau(m, n);
    for (long ci = 0; ci < n; ++ci)
      for (long k = 0; k < n; ++k) {
        const double *h = &H_[static_cast<std::size_t>((ci * n + k) * m)];
        double s = 0.0;
        for (long i = 0; i < m; ++i) s += h[i] * y[i];
        hy(ci, k) = s;
      }
    for (long i = 0; i < m; ++i)
      for (long k = 0; k < n; ++k) {
        double s = 0.0;
        for (long ci = 0; ci < n; ++ci)
          s += wtau[ci] * H_[static_cast<std::size_t>((ci * n + k) * m + i)];
        htau(i, k) = s;
      }
    const Matrix inner = htau - jw * hy;
    Matrix dpu = -hy;
    dpu.noalias() -= ainvj.transpose() * inner;
    Matrix stiff = kn_.asDiagonal() * dd_;
    stiff.diagonal() += dul - dcl.cwiseProduct(v);
    tqn_.noalias() = proj * stiff;
    tqn_ += dpu;
    tvn_ = -(proj * damp.asDiagonal());
  }

  // out[c, k] += sum_i H[c, k, i] f_i.
  void add_hessian_product(const Vector &f, Matrix &out) const {
    const long n = n_, m = m_;
    for (long ci = 0; ci < n; ++ci)
      for (long k = 0; k < n; ++k) {
        const double *h = &H_[static_cast<std::size_t>((ci * n + k) * m)];
        double s = 0.0;
        for (long i = 0; i < m; ++i) s += h[i] * f[i];
        out(ci, k) += s;
      }
  }

  // The decision at the next sample (ocr.control.period._update); false on a runaway.
  bool update(long samples, const Matrix &J, const RowMatrix &dw, const Vector &w,
              const Map &gradient, const CMap &u, Map &u1) {
    Vector tau_o;
    if (task_force_) {
      double eta = ts_ / tc_;
      const double elapsed = static_cast<double>(samples) * ts_;
      if (ramp_ && elapsed < tc_) eta *= elapsed / tc_;
      // W G W and W w: the step in the weighted coordinates (updates.gauss_newton_step)
      const RowMatrix g = weighted_ ? RowMatrix(weights_.asDiagonal() * dw * weights_.asDiagonal())
                                    : dw;
      const Matrix kg = k_o_.asDiagonal() * g;
      Matrix normal = g.transpose() * kg;
      const double scale = normal.trace() / static_cast<double>(normal.rows());
      if (scale == INFINITY) {  // G overflowed: NaN, as updates.gauss_newton_step (the guard)
        u1 = Vector::Constant(u.size(), NAN);
      } else if (!(scale > 0.0) || eta == 0.0) {
        u1 = u;
      } else {
        normal.diagonal().array() += lm_ * scale;
        const Vector rhs = kg.transpose() * (weighted_ ? Vector(weights_.cwiseProduct(w)) : w);
        const Vector delta = normal.partialPivLu().solve(rhs);
        u1 = weighted_ ? Vector(u + weights_.cwiseProduct(eta * delta)) : Vector(u + eta * delta);
      }
      if (clamp_) {
        const Vector jt = J.transpose() * u1;
        double ratio = -INFINITY;
        for (long j = 0; j < n_; ++j) ratio = std::max(ratio, std::abs(jt[j]) / bound_[j]);
        if (ratio > 1.0) u1 /= ratio;
      }
      tau_o = J.transpose() * u1;
    } else {
      u1 = u - step_scale_.cwiseProduct(gradient);
      if (clamp_)
        for (long j = 0; j < n_; ++j) u1[j] = std::min(std::max(u1[j], -bound_[j]), bound_[j]);
      tau_o = u1;
    }
    return !(tau_o.cwiseAbs().maxCoeff() > max_tau_o_);
  }

  const Vector &stage_q(int i) {
    if (flat_) return x_[i];
    if (i == 0) return q0_;
    pinocchio::integrate(model_, q0_, x_[i], qs_);
    return qs_;
  }

  void rates(int i) {
    const Vector &q = stage_q(i);
    pinocchio::computeABADerivatives(model_, sens_, CRef(q), CRef(v_[i]), CRef(tau_));
    minv_ = sens_.Minv;
    minv_.triangularView<Eigen::StrictlyLower>() = minv_.transpose();  // upper is filled
    a_[i] = sens_.ddq;
    ae_[i].noalias() = sens_.ddq_dq * xe_[i];
    ae_[i].noalias() += sens_.ddq_dv * ve_[i];
    ae_[i].noalias() += minv_ * d_;
  }

  void stage(int to, int from, double s) {
    x_[to] = x_[0] + s * v_[from];
    xe_[to] = xe_[0] + s * ve_[from];
    v_[to] = v_[0] + s * a_[from];
    ve_[to] = ve_[0] + s * ae_[from];
  }

  // (S_q, S_v) at the next sample, by the scheme (ocr.control.sensitivity, schemes).
  void propagate(const CMap &q, const CMap &v, const Map &tau, const CRMap &s_q,
                 const CRMap &s_v, RMap &s_q1, RMap &s_v1) {
    tau_ = tau;
    if (flat_)
      x_[0] = q;
    else
      q0_ = q;
    v_[0] = v;
    xe_[0] = s_q;
    ve_[0] = s_v;
    if (scheme_ == kRK4)
      propagate_rk4();
    else if (scheme_ == kHeun)
      propagate_heun();
    else if (scheme_ == kFrozen)
      propagate_frozen(q, v);
    else
      propagate_euler();
    s_q1 = xe_[0];
    s_v1 = ve_[0];
  }

  // RK4 on (q, S_q) with velocities (v, S_v), tau and D held (the loaded stage 0).
  void propagate_rk4() {
    rk4_substeps(
        ts_, substeps_, [this](int) { if (!flat_) x_[0].setZero(); },
        [this](int i) { rates(i); }, [this](int to, int from, double c) { stage(to, from, c); },
        [this](double sixth) {
          x_[0] = x_[0] + sixth * (((v_[0] + 2.0 * v_[1]) + 2.0 * v_[2]) + v_[3]);
          xe_[0] = xe_[0] + sixth * (((ve_[0] + 2.0 * ve_[1]) + 2.0 * ve_[2]) + ve_[3]);
          v_[0] = v_[0] + sixth * (((a_[0] + 2.0 * a_[1]) + 2.0 * a_[2]) + a_[3]);
          ve_[0] = ve_[0] + sixth * (((ae_[0] + 2.0 * ae_[1]) + 2.0 * ae_[2]) + ae_[3]);
        },
        [this](int s) { next_substep(s); });
  }

  // The start of the next substep on a Lie group (none after the last).
  void next_substep(int s) {
    if (!flat_ && s + 1 < substeps_) {
      pinocchio::integrate(model_, q0_, x_[0], qs_);
      q0_ = qs_;
    }
  }

  // Heun (explicit trapezoid) on the same system: 2 derivative calls per substep
  // (ocr.control.schemes.heun_step).
  void propagate_heun() {
    const double h = ts_ / substeps_, half = 0.5 * h;
    for (int s = 0; s < substeps_; ++s) {
      if (!flat_) x_[0].setZero();
      rates(0);
      stage(1, 0, h);
      rates(1);
      xe_[0] = xe_[0] + half * (ve_[0] + ve_[1]);
      ve_[0] = ve_[0] + half * (ae_[0] + ae_[1]);
      if (s + 1 < substeps_) {
        x_[0] = x_[0] + half * (v_[0] + v_[1]);
        v_[0] = v_[0] + half * (a_[0] + a_[1]);
      }
      next_substep(s);
    }
  }

  // Explicit Euler: 1 derivative call per substep (ocr.control.schemes.euler_step).
  void propagate_euler() {
    const double h = ts_ / substeps_;
    for (int s = 0; s < substeps_; ++s) {
      if (!flat_) x_[0].setZero();
      rates(0);
      xe_[0] = xe_[0] + h * ve_[0];
      ve_[0] = ve_[0] + h * ae_[0];
      if (s + 1 < substeps_) {
        x_[0] = x_[0] + h * v_[0];
        v_[0] = v_[0] + h * a_[0];
      }
      next_substep(s);
    }
  }

  // RK4 on the variational equation alone with A_q, A_v, M^-1 held at (q, v, tau): one
  // derivative call per period (ocr.control.schemes.frozen_step).
  void propagate_frozen(const CMap &q, const CMap &v) {
    pinocchio::computeABADerivatives(model_, sens_, CRef(q), CRef(v), CRef(tau_));
    minv_ = sens_.Minv;
    minv_.triangularView<Eigen::StrictlyLower>() = minv_.transpose();  // upper is filled
    g_.noalias() = minv_ * d_;
    const auto frozen_rates = [this](int i) {
      ae_[i].noalias() = sens_.ddq_dq * xe_[i];
      ae_[i].noalias() += sens_.ddq_dv * ve_[i];
      ae_[i] += g_;
    };
    const auto frozen_stage = [this](int to, int from, double c) {
      xe_[to] = xe_[0] + c * ve_[from];
      ve_[to] = ve_[0] + c * ae_[from];
    };
    rk4_substeps(
        ts_, substeps_, [](int) {}, frozen_rates, frozen_stage,
        [this](double sixth) {
          xe_[0] = xe_[0] + sixth * (((ve_[0] + 2.0 * ve_[1]) + 2.0 * ve_[2]) + ve_[3]);
          ve_[0] = ve_[0] + sixth * (((ae_[0] + 2.0 * ae_[1]) + 2.0 * ae_[2]) + ae_[3]);
        },
        [](int) {});
  }

  // computeABADerivatives calls per period of the scheme (the benchmark's kernel).
  int derivative_calls() const {
    if (scheme_ == kFrozen) return 1;
    return (scheme_ == kRK4 ? 4 : scheme_ == kHeun ? 2 : 1) * substeps_;
  }

  static constexpr int kRK4 = 0, kHeun = 1, kFrozen = 2, kEuler = 3;
  int scheme_ = kRK4;
  RowMatrix g_;

  nb::object owner_;  // the Python model, kept alive
  pinocchio::Model &model_;
  pinocchio::Data data_, sens_, grav_;
  pinocchio::FrameIndex frame_;
  std::vector<int> axes_;
  TaskKind kind_ = TaskKind::position;
  bool weighted_ = false;
  Vector weights_;
  bool task_force_, clamp_, freeze_, closed_loop_, ramp_, gravity_;
  int substeps_;
  long n_ = 0, nq_ = 0, m_ = 0, c_ = 0, state_size_ = 0, signal_size_ = 0;
  bool flat_ = true, limited_ = false, damped_ = false;
  Gain kp_, kd_, ki_;
  bool full_ = false;  // some gain is a full matrix
  Vector limit_, alpha_, cost_, k_o_, step_scale_, bound_, damping_;
  double ts_ = 0.0, max_tau_o_ = 0.0, tc_ = 1.0, lm_ = 0.0;
  Eigen::Matrix<double, 6, Eigen::Dynamic> jac6_;
  Matrix J_, N_, tq_, tv_, dg_, minv_;
  std::vector<double> H_;
  RowMatrix d_;
  Vector x_[4], v_[4], a_[4];
  RowMatrix xe_[4], ve_[4], ae_[4];
  Vector q0_, qs_, tau_;
  // The null-space term.
  bool null_ = false, inertia_ = false;
  Vector kn_, bn_, lo_, hi_, band_, kl_, cl_, taun_, qv_, dq_, rest_;
  double damper_band_ = 1.0, hold_ = 0.01;
  std::vector<long> iq_, iv_;
  Matrix tqn_, tvn_, dd_, metric_;
  double eps_ = 0.0;
};

void register_period(nb::module_ &m) {
  nb::class_<OptimalPeriod, ControlPeriod>(m, "OptimalPeriod")
      .def(nb::init<nb::object, long, std::vector<int>, bool, std::vector<std::vector<double>>,
                    std::vector<double>, bool, bool, bool, bool, bool, int>(),
           nb::arg("model"), nb::arg("frame_id"), nb::arg("axes"), nb::arg("task_force"),
           nb::arg("vectors"), nb::arg("scalars"), nb::arg("clamp"), nb::arg("freeze"),
           nb::arg("closed_loop"), nb::arg("ramp"), nb::arg("gravity"), nb::arg("substeps"))
      .def("step", &OptimalPeriod::step, nb::arg("q"), nb::arg("v"), nb::arg("x_d"),
           nb::arg("xd_d"), nb::arg("state"), nb::arg("samples"), nb::arg("next"),
           nb::arg("signals"), nb::arg("saturated"),
           "One control period; 0, or 1 (non-finite) / 2 (runaway) for the Python period to "
           "raise.")
      .def("set_null", &OptimalPeriod::set_null, nb::arg("stiffness"), nb::arg("damping"),
           nb::arg("idx_q"), nb::arg("idx_v"), nb::arg("lower"), nb::arg("upper"),
           nb::arg("band"), nb::arg("limit_stiffness"),
           nb::arg("limit_damping"), nb::arg("damper_band"),
           nb::arg("damper_hold"), "Switch the null-space term on.")
      .def("set_rest", &OptimalPeriod::set_rest, nb::arg("q_rest"), nb::arg("metric"),
           nb::arg("eps"), "The null-space term's rest posture, metric (empty: I) and eps.")
      .def("kernel", &OptimalPeriod::kernel, nb::arg("q"), nb::arg("v"), nb::arg("tau"),
           nb::arg("repeats"), "Only the period's Pinocchio calls, `repeats` times (benchmarks).")
      .def("set_task", &OptimalPeriod::set_task, nb::arg("kind"), nb::arg("weights"),
           "The task's kind (0 position, 1 orientation, 2 pose) and weights (empty: none).")
      .def("set_scheme", &OptimalPeriod::set_scheme, nb::arg("scheme"),
           "The sensitivity scheme: 0 rk4 (the default), 1 heun, 2 rk4-frozen, 3 euler.")
      .def_prop_ro("state_size", &OptimalPeriod::state_size)
      .def_prop_ro("signal_size", &OptimalPeriod::signal_size)
      .def_prop_ro("columns", &OptimalPeriod::columns);
}

}  // namespace ocr_native
