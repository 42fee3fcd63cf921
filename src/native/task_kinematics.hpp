// The task kinematics of the compiled period: the C++ image of ocr.kinematics.tasks (position,
// orientation, pose), one function per task kind filling e, edot, J = -de/dq, N = -d(edot)/dq
// and H[c, k, i] = dJ[i, c]/dq_k (the period needs no bias: it is the baselines').
//
// Axes are coded 0, 1, 2 for the world translations x, y, z and 3, 4, 5 for the world rotations
// rx, ry, rz, in the tasks' canonical order (linear rows first, each part sorted). Targets come
// as two flat arrays, per kind:
//   position:    value = x_d on the m axes        | rate = xdot_d on the m axes
//   orientation: value = R_d (9, row-major)        | rate = omega_d (3, world)
//   pose:        value = x_d (3) | R_d (9, row-major) | rate = xdot_d (3) | omega_d (3)
// H is flat, H[(c * n + k) * m + i], as numpy's C order of the Python task's (n, n, m).
#pragma once

#include <Eigen/Core>

#include <vector>

namespace ocr_native {

using VecRef = Eigen::Ref<const Eigen::VectorXd>;

enum class TaskKind : int { position = 0, orientation = 1, pose = 2 };

// What a task evaluation reads besides (q, v): the frame's world-aligned (6, n) Jacobian and
// its placement (translation, rotation), computed by the caller in one kinematics pass.
struct FrameKinematics {
  const Eigen::Matrix<double, 6, Eigen::Dynamic> &jac6;
  const Eigen::Vector3d &translation;
  const Eigen::Matrix3d &rotation;
};

// The outputs, sized by the caller: e, edot (m), J, N (m, n), H (n * n * m).
struct TaskTerms {
  double *e;
  double *edot;
  Eigen::MatrixXd &J;
  Eigen::MatrixXd &N;
  std::vector<double> &H;
};

// The target arrays' sizes of a kind on m axes (value, rate).
long target_value_size(TaskKind kind, long m);
long target_rate_size(TaskKind kind, long m);

// Throws nb::value_error when the axis codes do not fit the kind (position: 0-2, orientation:
// 3-5, pose: any; strictly increasing; at least one).
void check_task_axes(TaskKind kind, const std::vector<int> &axes);

// ocr.kinematics.tasks.PositionTask.evaluate: e = x_d - x, edot = xdot_d - J v.
void position_task(const FrameKinematics &f, const std::vector<int> &axes, const VecRef &v,
                   const double *value, const double *rate, TaskTerms &out);

// ocr.kinematics.tasks.OrientationTask.evaluate: e = log(R_d R^T) in world axes.
void orientation_task(const FrameKinematics &f, const std::vector<int> &axes, const VecRef &v,
                      const double *value, const double *rate, TaskTerms &out);

// ocr.kinematics.tasks.PoseTask.evaluate: the position rows over the orientation rows.
void pose_task(const FrameKinematics &f, const std::vector<int> &axes, const VecRef &v,
               const double *value, const double *rate, TaskTerms &out);

// The kind's function.
void task_terms(TaskKind kind, const FrameKinematics &f, const std::vector<int> &axes,
                const VecRef &v, const double *value, const double *rate, TaskTerms &out);

}  // namespace ocr_native
