// The rigid-body terms of the arm from Pinocchio's C++ API (Eq. 20 without the payload):
// M + J_m, h + g, g, C^T theta_dot, and the point kinematics (position, linear LWA Jacobian,
// classical drift) of the hand, the payload point and the brace points. The only header that
// stands for Pinocchio; its two translation units (rigid_body.cpp, model_io.cpp) are the only ones
// that include Pinocchio's headers.
//
// Two levels, so that the finite-difference probes of the Jacobian pay only for what they change:
// the configuration terms (Pinocchio's crba in the WORLD convention: M + J_m, the placements, the
// world joint Jacobians; the frame positions and Jacobians; g) and the velocity terms (h + g and
// the classical drifts, from one world-frame Newton-Euler pass over crba's placements, see
// rigid_body.cpp).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "problem.hpp"

namespace bracing {

//! A frame's point kinematics at one state, world frame.
struct PointTerms {
  Vec3 r = Vec3::Zero();   //!< position [m]
  Mat3X J;                 //!< linear LOCAL_WORLD_ALIGNED Jacobian (3, n) [m/rad]
  Vec3 a0 = Vec3::Zero();  //!< classical acceleration at theta_ddot = 0, J_dot theta_dot [m/s^2]
};

//! Pinocchio's terms at one state for the arm without its payload.
struct BodyTerms {
  Mat M0;                          //!< (n, n) M + J_m, full symmetric [kg m^2]
  Vec nle0;                        //!< (n,) h + g [N m]
  Vec g0;                          //!< (n,) g [N m] (only when asked)
  Vec coriolis_T_v;                //!< (n,) C_0^T theta_dot [N m] (only when asked)
  PointTerms hand, payload;        //!< the hand has no drift (Eq. 24 uses r_h and J_h only)
  std::vector<PointTerms> brace;   //!< (p,)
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
  void compute(const Vec& q, const Vec& v, bool with_gravity, bool with_coriolis,
               BodyTerms& out, bool with_payload = true);

  //! The positions [m] of the hand and the brace points at q alone (forward kinematics into a
  //! Data of its own: the terms of compute() stay valid).
  void positions(const Vec& q, Vec3& hand, std::vector<Vec3>& brace);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace bracing
