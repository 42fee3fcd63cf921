// The task kinematics of the compiled period (see task_kinematics.hpp): the formulas of
// ocr/kinematics/tasks/position.py, orientation.py, pose.py and so3.py, operation for operation
// where it matters (the log map's coefficients and their series), Eigen's products elsewhere.
// Only header templates of Pinocchio on Eigen 3x3 are used here (log3): nothing from
// libpinocchio_default, no model algorithm.

#include "task_kinematics.hpp"

#include <nanobind/nanobind.h>

#include <pinocchio/spatial.hpp>

#include <algorithm>
#include <cmath>
#include <cstddef>

namespace ocr_native {

namespace nb = nanobind;

namespace {

using Matrix3 = Eigen::Matrix3d;
using Vector3 = Eigen::Vector3d;
using RowMatrix3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

// Below this angle [rad] c and c'/theta come from their series (ocr.kinematics.tasks.so3).
constexpr double kSeries = 0.3;
constexpr double kA0 = 1.0 / 12, kA2 = 1.0 / 720, kA4 = 1.0 / 30240, kA6 = 1.0 / 1209600,
                 kA8 = 1.0 / 47900160, kA10 = 1382.0 / (4096.0 * 638512875.0);

// (c(theta), c'(theta)/theta) of A = I + [phi]/2 + c [phi]^2 (so3.log_coefficients).
void log_coefficients(double theta, double &c, double &dc) {
  if (theta < kSeries) {
    const double t2 = theta * theta;
    c = kA0 + t2 * (kA2 + t2 * (kA4 + t2 * (kA6 + t2 * (kA8 + t2 * kA10))));
    dc = 2 * kA2 + t2 * (4 * kA4 + t2 * (6 * kA6 + t2 * (8 * kA8 + t2 * 10 * kA10)));
    return;
  }
  const double half = 0.5 * theta;
  const double s = std::sin(half), co = std::cos(half);
  const double cot = co / s;
  c = 1.0 / (theta * theta) - cot / (2.0 * theta);
  const double d = -2.0 / (theta * theta * theta) + 1.0 / (4.0 * theta * s * s) +
                   cot / (2.0 * theta * theta);
  dc = d / theta;
}

Matrix3 skew(const Vector3 &w) {
  Matrix3 s;
  s << 0.0, -w[2], w[1], w[2], 0.0, -w[0], -w[1], w[0], 0.0;
  return s;
}

inline double &h_at(std::vector<double> &H, long n, long m, long c, long k, long i) {
  return H[static_cast<std::size_t>((c * n + k) * m + i)];
}

// Rows row0 .. row0 + axes.size() of a linear part: J = the frame Jacobian's rows, H[c, k, i] =
// (w_a x J_b)[axis], a = min(c, k), b = max(c, k), N = sum_c v_c H[c]; e = x_d - x and edot =
// xdot_d - J v, the target read at the row's index (position) or at its axis (pose: full 3-D).
void linear_rows(const FrameKinematics &f, const std::vector<int> &axes, long row0,
                 const VecRef &v, const double *x_d, const double *xd_d, bool full,
                 TaskTerms &out) {
  const auto &jac6 = f.jac6;
  const long n = jac6.cols(), m = out.J.rows();
  const long ml = static_cast<long>(axes.size());
  for (long i = 0; i < ml; ++i) out.J.row(row0 + i) = jac6.row(axes[i]);
  for (long ci = 0; ci < n; ++ci)
    for (long k = 0; k < n; ++k) {
      const long a = std::min(ci, k), b = std::max(ci, k);
      for (long i = 0; i < ml; ++i) {
        const int p = (axes[i] + 1) % 3, r = (axes[i] + 2) % 3;
        h_at(out.H, n, m, ci, k, row0 + i) =
            jac6(3 + p, a) * jac6(r, b) - jac6(3 + r, a) * jac6(p, b);
      }
    }
  for (long i = 0; i < ml; ++i) {
    for (long k = 0; k < n; ++k) {
      double s = 0.0;
      for (long ci = 0; ci < n; ++ci) s += v[ci] * h_at(out.H, n, m, ci, k, row0 + i);
      out.N(row0 + i, k) = s;
    }
    const long at = full ? axes[i] : i;
    out.e[row0 + i] = x_d[at] - f.translation[axes[i]];
    out.edot[row0 + i] = xd_d[at] - out.J.row(row0 + i).dot(v);
  }
}

// Rows row0 .. of an angular part on the world rotation axes `axes` (0-2), from R_d (row-major
// 9) and omega_d (3): AngularPart.terms of ocr/kinematics/tasks/orientation.py.
void angular_rows(const FrameKinematics &f, const std::vector<int> &axes, long row0,
                  const VecRef &v, const double *rotation, const double *rate, TaskTerms &out) {
  const auto &jac6 = f.jac6;
  const long n = jac6.cols(), m = out.J.rows();
  const long mr = static_cast<long>(axes.size());
  const Matrix3 rd = Eigen::Map<const RowMatrix3>(rotation);
  const Vector3 wd = Eigen::Map<const Vector3>(rate);
  const Matrix3 E = rd * f.rotation.transpose();
  const Vector3 phi = pinocchio::log3(E);
  const double theta2 = phi.dot(phi);
  double c = 0.0, dc = 0.0;
  log_coefficients(std::sqrt(theta2), c, dc);
  const Matrix3 P2 = phi * phi.transpose() - theta2 * Matrix3::Identity();  // [phi]^2
  const Matrix3 A = (Matrix3::Identity() + 0.5 * skew(phi)) + c * P2;
  Matrix3 D[3];  // D[j] = dA/dphi_j
  for (int j = 0; j < 3; ++j) {
    const Vector3 ej = Vector3::Unit(j);
    const Vector3 cphi = c * phi;
    D[j] = cphi * ej.transpose() + ej * cphi.transpose() - 2.0 * cphi[j] * Matrix3::Identity();
    D[j] += 0.5 * skew(ej);
    D[j] += (dc * phi[j]) * P2;
  }
  const auto jw = jac6.bottomRows<3>();
  const Eigen::Matrix<double, 3, Eigen::Dynamic> Jw = A * jw;  // all three rows of A J_w
  const Vector3 omega = jw * v;
  const Vector3 edot = A.transpose() * wd - A * omega;
  Eigen::Matrix<double, 3, Eigen::Dynamic> Dw[3];  // Dw[j](i, c) = (D[j] w_c)_i
  for (int j = 0; j < 3; ++j) Dw[j] = D[j] * jw;
  for (long ci = 0; ci < n; ++ci)
    for (long k = 0; k < n; ++k) {
      Vector3 dw = Vector3::Zero();  // d(w_c)/dq_k = w_k x w_c for an ancestor k < c
      if (k < ci) dw = jw.col(k).cross(jw.col(ci));
      for (long ii = 0; ii < mr; ++ii) {
        const int i = axes[ii];
        double h = A.row(i).dot(dw);
        h -= Jw(0, k) * Dw[0](i, ci) + Jw(1, k) * Dw[1](i, ci) + Jw(2, k) * Dw[2](i, ci);
        h_at(out.H, n, m, ci, k, row0 + ii) = h;
      }
    }
  const bool moving = wd[0] != 0.0 || wd[1] != 0.0 || wd[2] != 0.0;
  for (long ii = 0; ii < mr; ++ii) {
    const int i = axes[ii];
    const long row = row0 + ii;
    out.J.row(row) = Jw.row(i);
    Vector3 dtw = Vector3::Zero();  // dtw[j] = (D[j]^T w_d)_i: -d(A^T w_d)/dq = dtw . J_k
    if (moving)
      for (int j = 0; j < 3; ++j) dtw[j] = D[j].col(i).dot(wd);
    for (long k = 0; k < n; ++k) {
      double s = 0.0;
      for (long ci = 0; ci < n; ++ci) s += v[ci] * h_at(out.H, n, m, ci, k, row);
      if (moving) s += dtw.dot(Jw.col(k));
      out.N(row, k) = s;
    }
    out.e[row] = phi[i];
    out.edot[row] = edot[i];
  }
}

std::vector<int> part(const std::vector<int> &axes, bool rotational) {
  std::vector<int> out;
  for (int a : axes)
    if ((a >= 3) == rotational) out.push_back(rotational ? a - 3 : a);
  return out;
}

}  // namespace

long target_value_size(TaskKind kind, long m) {
  switch (kind) {
    case TaskKind::position: return m;
    case TaskKind::orientation: return 9;
    case TaskKind::pose: return 12;
  }
  return 0;
}

long target_rate_size(TaskKind kind, long m) {
  switch (kind) {
    case TaskKind::position: return m;
    case TaskKind::orientation: return 3;
    case TaskKind::pose: return 6;
  }
  return 0;
}

void check_task_axes(TaskKind kind, const std::vector<int> &axes) {
  if (axes.empty()) throw nb::value_error("a task has at least one axis");
  const int lo = kind == TaskKind::orientation ? 3 : 0;
  const int hi = kind == TaskKind::position ? 2 : 5;
  for (std::size_t i = 0; i < axes.size(); ++i) {
    if (axes[i] < lo || axes[i] > hi)
      throw nb::value_error("axis codes: 0-2 for x y z (position, pose), 3-5 for rx ry rz "
                            "(orientation, pose)");
    if (i > 0 && axes[i] <= axes[i - 1])
      throw nb::value_error("task axes must be distinct and in canonical order");
  }
}

void position_task(const FrameKinematics &f, const std::vector<int> &axes, const VecRef &v,
                   const double *value, const double *rate, TaskTerms &out) {
  linear_rows(f, axes, 0, v, value, rate, false, out);
}

void orientation_task(const FrameKinematics &f, const std::vector<int> &axes, const VecRef &v,
                      const double *value, const double *rate, TaskTerms &out) {
  angular_rows(f, part(axes, true), 0, v, value, rate, out);
}

void pose_task(const FrameKinematics &f, const std::vector<int> &axes, const VecRef &v,
               const double *value, const double *rate, TaskTerms &out) {
  const std::vector<int> lin = part(axes, false), rot = part(axes, true);
  if (!lin.empty()) linear_rows(f, lin, 0, v, value, rate, true, out);
  if (!rot.empty())
    angular_rows(f, rot, static_cast<long>(lin.size()), v, value + 3, rate + 3, out);
}

void task_terms(TaskKind kind, const FrameKinematics &f, const std::vector<int> &axes,
                const VecRef &v, const double *value, const double *rate, TaskTerms &out) {
  switch (kind) {
    case TaskKind::position: position_task(f, axes, v, value, rate, out); return;
    case TaskKind::orientation: orientation_task(f, axes, v, value, rate, out); return;
    case TaskKind::pose: pose_task(f, axes, v, value, rate, out); return;
  }
}

}  // namespace ocr_native
