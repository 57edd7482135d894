// The rigid-body terms of the arm from Pinocchio's C++ API (Eq. 20 without the payload; the Python
// twin is bracing/rigid_body.py, on Pinocchio's own algorithms): M + J_m, h + g, g,
// C^T theta_dot, and the point kinematics (position, linear LWA Jacobian, classical drift) of the
// hand, the payload point and the brace points. The only header that
// stands for Pinocchio; its two translation units (rigid_body.cpp, model_io.cpp) are the only ones
// that include Pinocchio's headers.
//
// Pinocchio supplies the model, the kinematics (placements, the joints' motion subspaces in the
// world frame: computeJointJacobians) and the link inertias; M + J_m, h + g and g come from the
// composite rigid-body and recursive Newton-Euler algorithms in the world frame on 3-vectors
// (rigid_body.cpp: at these sizes a third of the cost of Pinocchio's generic crba and
// nonLinearEffects; tests/test_native_rigid_body.py holds them equal to Pinocchio's).
// Two levels, so that the finite-difference probes of the Jacobian pay only for what they change:
// the configuration terms (M + J_m, the frame positions and Jacobians, g) and the velocity terms
// (h + g and the classical drifts).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "problem.hpp"

namespace bracing {

//! One joint of the kinematic tree at the current configuration, world frame (index 0: the
//! universe): its body's mass, centre of mass and rotational inertia about it, the joint's motion
//! subspace S = (sw, sv) (angular; linear part at the world origin), its velocity column and
//! its parent joint.
struct ChainJoint {
  double m = 0.0;
  Vec3 c = Vec3::Zero(), sv = Vec3::Zero(), sw = Vec3::Zero();
  Mat3 I = Mat3::Zero();
  int col = 0;
  int parent = 0;
};

//! The world-frame state of the tree after RigidBody::compute() (what derivatives.hpp
//! differentiates): per joint, the body twist (w, vo) and its spatial acceleration (dw, ao) at
//! theta_ddot = 0 without gravity, every motion at the world origin, and each body's spatial
//! inertia about the origin (mass m, first moment h = m c, I_O = I_c + m (|c|^2 1 - c c^T)).
struct ChainState {
  std::vector<ChainJoint> joints;
  std::vector<Vec3> w, vo, dw, ao;
  std::vector<double> m;
  std::vector<Vec3> h;
  std::vector<Mat3> Io;
  Vec3 gravity = Vec3::Zero();  //!< g_w [m/s^2]
};

//! A frame's point kinematics at one state, world frame.
struct PointTerms {
  int joint = 0;           //!< the joint whose body carries the point
  Vec3 r = Vec3::Zero();   //!< position [m] (Eq. 3)
  Mat3X J;                 //!< linear LOCAL_WORLD_ALIGNED Jacobian (3, n) [m/rad] (Eq. 4)
  Vec3 a0 = Vec3::Zero();  //!< classical acceleration at theta_ddot = 0, J_dot theta_dot [m/s^2]
                           //!< (the drift of Eq. 12)
};

//! Pinocchio's terms at one state for the arm without its payload.
struct BodyTerms {
  Mat M0;                          //!< (n, n) M + J_m, full symmetric [kg m^2]
  Vec nle0;                        //!< (n,) h + g [N m]
  Vec g0;                          //!< (n,) g [N m] (only when asked)
  Vec coriolis_T_v;                //!< (n,) C_0^T theta_dot [N m] (only when asked)
  PointTerms hand, payload;        //!< the hand has no drift (Eq. 24 uses r_h and J_h only)
  std::vector<PointTerms> brace;   //!< (p,): r of every point, J and a0 of the points asked
  //! the last compute() kept the configuration terms (its q was the one of the call before)
  bool same_q = false;
  //! ... and the velocity terms too (the same q and theta_dot)
  bool same_v = false;
};

class RigidBody {
 public:
  //! Loads the model from Pinocchio's text archive; checks the frame ids and the joints (one
  //! degree of freedom each, revolute, continuous or prismatic, as bracing.model allows).
  RigidBody(const std::string& model_text, int hand_fid, int payload_fid,
            const std::vector<int>& brace_fids);
  ~RigidBody();
  RigidBody(const RigidBody&) = delete;
  RigidBody& operator=(const RigidBody&) = delete;

  int nq() const;
  int nv() const;
  Vec3 gravity() const;  //!< g_w [m/s^2]

  //! Every term at (q, v = theta_dot) into ``out``. At the q of the previous call into the same
  //! ``out`` (with the same requests) the configuration terms are kept, at the same q and v
  //! everything is (out.same_q, out.same_v say which). ``with_payload``: the payload point's
  //! Jacobian and drift (not needed while the payload is 0 kg and nothing estimates it).
  //! ``braces`` (p,): the brace points that need J and the drift (null: all).
  void compute(const Vec& q, const Vec& v, bool with_gravity, bool with_coriolis,
               BodyTerms& out, bool with_payload = true,
               const std::vector<char>* braces = nullptr);

  //! The positions [m] of the hand and the brace points at q alone (forward kinematics into a
  //! Data of its own: the terms of compute() stay valid).
  void positions(const Vec& q, Vec3& hand, std::vector<Vec3>& brace);

  //! The world-frame tree state of the last compute() (valid until the next one).
  const ChainState& chain() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace bracing
