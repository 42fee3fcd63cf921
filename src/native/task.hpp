// The position task's first-order kinematics (ocr.kinematics.tasks.position.PositionTask
// .first_order): one pass of computeJointJacobians, the frame's placement and its world-aligned
// (6, n) Jacobian, J its rows on the task axes. Used by the PID period (pid.cpp).
#pragma once

#include "common.hpp"

#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>

#include <vector>

namespace ocr_native {

// x (m) on the axes and J (m, n) at q; jac6 is a (6, n) scratch.
template <typename QVector, typename XVector>
void position_first_order(const pinocchio::Model &model, pinocchio::Data &data,
                          pinocchio::FrameIndex frame, const std::vector<int> &axes,
                          const QVector &q, Eigen::Matrix<double, 6, Eigen::Dynamic> &jac6,
                          Eigen::MatrixXd &J, XVector &x) {
  pinocchio::computeJointJacobians(model, data, Eigen::Ref<const Eigen::VectorXd>(q));
  const pinocchio::SE3 &placement = pinocchio::updateFramePlacement(model, data, frame);
  jac6.setZero();
  pinocchio::getFrameJacobian(model, data, frame, pinocchio::LOCAL_WORLD_ALIGNED, jac6);
  for (std::size_t i = 0; i < axes.size(); ++i) {
    J.row(static_cast<long>(i)) = jac6.row(axes[i]);
    x[static_cast<long>(i)] = placement.translation()[axes[i]];
  }
}

}  // namespace ocr_native
