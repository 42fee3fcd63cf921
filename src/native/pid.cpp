// PidPeriod: the C++ image of ocr.control.pid.CartesianPID.step on a position task (any subset
// of x y z): tau = sat(J^T F - B v [+ g(q)]), F = K_p e + K_d edot + K_i z, then z <- z + T_s e
// clamped to the integral limit; on an orientation or pose task (kind 1, 2: axis codes and
// targets of task_kinematics.hpp) e, edot and J are the task's (OrientationTask / PoseTask
// .first_order, through task_terms). The closed loop of run.cpp calls it through ControlPeriod; the
// state is z (m), the signals the common layout of period.hpp with tau_o = 0, cost = 0 and no
// gradient. A non-finite torque returns 1: the Python PID reruns the sample and raises.

#include "period.hpp"
#include "task.hpp"
#include "task_kinematics.hpp"

#include <nanobind/ndarray.h>
#include <nanobind/stl/vector.h>

#include <pinocchio/algorithm/rnea.hpp>

#include <algorithm>
#include <cmath>
#include <vector>

namespace ocr_native {

namespace {

using Vector = Eigen::VectorXd;
using CMap = Eigen::Map<const Vector>;
using Map = Eigen::Map<Vector>;
using In = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using Out = nb::ndarray<double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using BoolOut = nb::ndarray<bool, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

}  // namespace

class PidPeriod : public ControlPeriod {
public:
  // vectors: kp, kd, ki, integral_limit (empty: none), tau_max, joint_damping.
  // kind: 0 position (axes 0-2), 1 orientation, 2 pose (axis codes of task_kinematics.hpp).
  PidPeriod(nb::object model, long frame_id, std::vector<int> axes,
            std::vector<std::vector<double>> vectors, double sample_time, bool gravity,
            int kind)
      : owner_(model), model_(model_from_python(model)), data_(model_),
        frame_(static_cast<pinocchio::FrameIndex>(frame_id)), axes_(axes), ts_(sample_time),
        gravity_(gravity), kind_(static_cast<TaskKind>(kind)) {
    n_ = model_.nv;
    nq_ = model_.nq;
    m_ = static_cast<long>(axes_.size());
    if (frame_id < 0 || frame_id >= static_cast<long>(model_.nframes))
      throw nb::value_error("frame_id out of range");
    if (kind < 0 || kind > 2) throw nb::value_error("task kinds: 0 position, 1 orientation, 2 pose");
    if (kind_ == TaskKind::position) {
      if (m_ < 1 || m_ > 3) throw nb::value_error("a position task has 1 to 3 axes");
      for (int a : axes_)
        if (a < 0 || a > 2) throw nb::value_error("axes are world axes 0, 1, 2");
    } else {
      check_task_axes(kind_, axes_);
    }
    check_size("vectors", vectors.size(), 6);
    kp_ = as_gain(vectors[0], m_, "kp");
    kd_ = as_gain(vectors[1], m_, "kd");
    ki_ = as_gain(vectors[2], m_, "ki");
    full_ = kp_.full || kd_.full || ki_.full;
    limited_ = !vectors[3].empty();
    if (limited_) limit_ = as_vector(vectors[3], m_, "integral_limit");
    bound_ = as_vector(vectors[4], n_, "tau_max");
    damping_ = as_vector(vectors[5], n_, "joint_damping");
    damped_ = (damping_.array() != 0.0).any();
    jac6_ = Eigen::Matrix<double, 6, Eigen::Dynamic>::Zero(6, n_);
    J_ = Eigen::MatrixXd::Zero(m_, n_);
    N_ = Eigen::MatrixXd::Zero(m_, n_);
    H_.assign(static_cast<std::size_t>(n_ * n_ * m_), 0.0);
    x_ = Vector::Zero(m_);
  }

  // advance() from Python, with its sizes checked (the agreement tests).
  int step(In q, In v, In x_d, In xd_d, In state, Out next, Out signals, BoolOut saturated) {
    check_size("q", q.shape(0), nq_);
    check_size("v", v.shape(0), n_);
    check_size("target x", x_d.shape(0), target_value_size(kind_, m_));
    check_size("target xd", xd_d.shape(0), target_rate_size(kind_, m_));
    check_size("state", state.shape(0), m_);
    check_size("next", next.shape(0), m_);
    check_size("signals", signals.shape(0), signal_size());
    check_size("saturated", saturated.shape(0), n_);
    return advance(q.data(), v.data(), x_d.data(), xd_d.data(), state.data(), 0, next.data(),
                   signals.data(), saturated.data());
  }

  long state_size() const override { return m_; }
  long signal_size() const override { return 3 * m_ + 3 * n_ + 1; }

  int advance(const double *qp, const double *vp, const double *xp, const double *xdp,
              const double *st, long /*samples*/, double *nx, double *sg,
              bool *sat) override {
    const long n = n_, m = m_;
    const CMap q(qp, nq_), v(vp, n), z(st, m);
    Map e(sg, m), edot(sg + m, m), force(sg + 2 * m, m), tau_c(sg + 3 * m, n),
        tau_o(sg + 3 * m + n, n), tau(sg + 3 * m + 2 * n, n), z1(nx, m);
    if (kind_ == TaskKind::position) {
      const CMap x_d(xp, m), xd_d(xdp, m);
      position_first_order(model_, data_, frame_, axes_, q, jac6_, J_, x_);
      e = x_d - x_;
      edot = xd_d - J_ * v;
    } else {  // (N and H are computed and unused: the PID reads e, edot, J)
      pinocchio::computeJointJacobians(model_, data_, Eigen::Ref<const Vector>(q));
      const pinocchio::SE3 &placement = pinocchio::updateFramePlacement(model_, data_, frame_);
      jac6_.setZero();
      pinocchio::getFrameJacobian(model_, data_, frame_, pinocchio::LOCAL_WORLD_ALIGNED, jac6_);
      const FrameKinematics f{jac6_, placement.translation(), placement.rotation()};
      TaskTerms out{sg, sg + m, J_, N_, H_};
      task_terms(kind_, f, axes_, Eigen::Ref<const Vector>(v), xp, xdp, out);
    }
    pid_force(kp_, kd_, ki_, full_, e, edot, z, force);
    tau_c.noalias() = J_.transpose() * force;
    if (damped_) tau_c -= damping_.cwiseProduct(v);
    if (gravity_)
      tau_c += pinocchio::computeGeneralizedGravity(model_, data_, Eigen::Ref<const Vector>(q));
    bool finite = true;
    for (long j = 0; j < n; ++j) {
      const double pre = tau_c[j];
      sat[j] = std::abs(pre) >= bound_[j];
      tau[j] = std::min(std::max(pre, -bound_[j]), bound_[j]);
      finite = finite && std::isfinite(tau[j]);
    }
    if (!finite) return 1;
    tau_o.setZero();
    sg[3 * m + 3 * n] = 0.0;
    z1 = z + ts_ * e;
    if (limited_)
      for (long i = 0; i < m; ++i) z1[i] = std::min(std::max(z1[i], -limit_[i]), limit_[i]);
    return 0;
  }

private:
  nb::object owner_;  // the Python model, kept alive
  pinocchio::Model &model_;
  pinocchio::Data data_;
  pinocchio::FrameIndex frame_;
  std::vector<int> axes_;
  double ts_;
  bool gravity_, limited_ = false, damped_ = false;
  TaskKind kind_;
  std::vector<double> H_;
  long n_ = 0, nq_ = 0, m_ = 0;
  Gain kp_, kd_, ki_;
  bool full_ = false;  // some gain is a full matrix
  Vector limit_, bound_, damping_, x_;
  Eigen::Matrix<double, 6, Eigen::Dynamic> jac6_;
  Eigen::MatrixXd J_, N_;
};

void register_pid(nb::module_ &m) {
  nb::class_<PidPeriod, ControlPeriod>(m, "PidPeriod")
      .def(nb::init<nb::object, long, std::vector<int>, std::vector<std::vector<double>>, double,
                    bool, int>(),
           nb::arg("model"), nb::arg("frame_id"), nb::arg("axes"), nb::arg("vectors"),
           nb::arg("sample_time"), nb::arg("gravity"), nb::arg("kind") = 0,
           "The Cartesian PID's period on a task of any kind (for the closed loop).")
      .def("step", &PidPeriod::step, nb::arg("q"), nb::arg("v"), nb::arg("x_d"),
           nb::arg("xd_d"), nb::arg("state"), nb::arg("next"), nb::arg("signals"),
           nb::arg("saturated"), "One period from Python; 0, or 1 (a non-finite torque).")
      .def_prop_ro("state_size", &PidPeriod::state_size)
      .def_prop_ro("signal_size", &PidPeriod::signal_size);
}

}  // namespace ocr_native
