#include "rigid_body.hpp"

#include <algorithm>
#include <sstream>
#include <stdexcept>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/algorithm/rnea.hpp>

#include "model_io.hpp"

namespace bracing {

namespace pin = pinocchio;

namespace {

//! The joints bracing.model accepts: one degree of freedom whose motion subspace is constant in
//! the joint frame (so the world-frame recursion below needs no joint bias acceleration).
bool supported_joint(const std::string& shortname) {
  static const char* const kinds[] = {
      "JointModelRX",   "JointModelRY",   "JointModelRZ",   "JointModelRevoluteUnaligned",
      "JointModelRUBX", "JointModelRUBY", "JointModelRUBZ", "JointModelRevoluteUnboundedUnaligned",
      "JointModelPX",   "JointModelPY",   "JointModelPZ",   "JointModelPrismaticUnaligned"};
  return std::find(std::begin(kinds), std::end(kinds), shortname) != std::end(kinds);
}

}  // namespace

struct RigidBody::Impl {
  pin::Model model;
  pin::Data data;
  pin::Data data_ref;  // computeCoriolisMatrix and positions() rewrite the kinematics
  int hand_fid = 0, payload_fid = 0;
  std::vector<int> brace_fids;
  std::vector<int> col;  // col[i]: the velocity index of joint i (one degree of freedom each)

  // what the BodyTerms of the last compute() hold: its address, q, v and the parts computed
  const BodyTerms* last_out = nullptr;
  Vec last_q, last_v;
  bool have_g = false, have_payload = false, have_coriolis = false;

  //! Position and linear LWA Jacobian of a frame (after crba: data.oMi and the world joint
  //! Jacobians data.J are current): the velocity of the point r from joint j's world column
  //! (v_j at the world origin, omega_j) is v_j + omega_j x r, for the joints that support it.
  void place(int fid, PointTerms& out) {
    const pin::Frame& frame = model.frames[static_cast<std::size_t>(fid)];
    const pin::SE3& oMi = data.oMi[frame.parentJoint];
    out.r = oMi.rotation() * frame.placement.translation() + oMi.translation();
    out.J.setZero(3, model.nv);
    for (const pin::JointIndex j : model.supports[frame.parentJoint]) {
      if (j == 0) continue;
      const auto Sj = data.J.col(col[j]);
      out.J.col(col[j]) = Sj.head<3>() + Sj.tail<3>().cross(out.r);
    }
  }

  //! Configuration terms at q: M + J_m (crba, WORLD convention: it leaves the placements oMi,
  //! the world joint Jacobians data.J and the composite inertias data.oYcrb), the body inertias in
  //! the world frame, the frame positions and Jacobians, and g when asked.
  void configure(const Vec& q, bool with_gravity, bool with_payload, BodyTerms& out) {
    pin::crba(model, data, q, pin::Convention::WORLD);
    out.M0 = data.M;
    out.M0.triangularView<Eigen::StrictlyLower>() = out.M0.transpose();
    for (pin::JointIndex i = 1; i < static_cast<pin::JointIndex>(model.njoints); ++i)
      data.oinertias[i] = data.oMi[i].act(model.inertias[i]);
    place(hand_fid, out.hand);
    if (with_payload) {
      place(payload_fid, out.payload);
    } else {
      out.payload.J.setZero(3, model.nv);
      out.payload.a0.setZero();
    }
    out.brace.resize(brace_fids.size());
    for (std::size_t k = 0; k < brace_fids.size(); ++k) place(brace_fids[k], out.brace[k]);
    if (with_gravity) {
      // g_k = S_k . (Y_i (-g_w)) with Y_i the composite inertia of the subtree of joint i (world
      // frame, crba's data.oYcrb): the static torque of everything the joint carries
      out.g0.resize(model.nv);
      const pin::Motion minus_g = -model.gravity;
      for (pin::JointIndex i = 1; i < static_cast<pin::JointIndex>(model.njoints); ++i)
        out.g0[col[i]] = data.J.col(col[i]).dot((data.oYcrb[i] * minus_g).toVector());
    }
    last_q = q;
    have_g = with_gravity;
    have_payload = with_payload;
  }

  //! Velocity terms at v for the configuration of the last configure(): h + g by the recursive
  //! Newton-Euler algorithm at theta_ddot = 0 in the world frame (Featherstone, Rigid Body
  //! Dynamics Algorithms, Sec. 5.3, with every quantity at the world origin), S_i = data.J's
  //! column of joint i:
  //!   ov_i = ov_parent + S_i v_i,   oa_i = oa_parent + ov_i x S_i v_i   (oa without gravity)
  //!   of_i = oI_i (oa_i - g_w) + ov_i x* (oI_i ov_i),   nle_i = S_i . sum_{j in subtree(i)} of_j
  //! (Pinocchio's nonLinearEffects does the same in the joint frames, with the joint models'
  //! calc again: tests/test_native_rigid_body.py holds the two equal). The point drifts follow
  //! from ov, oa of the point's joint.
  void velocity(const Vec& v, bool with_payload, BodyTerms& out) {
    const int nj = static_cast<int>(model.njoints);
    data.ov[0].setZero();
    data.oa[0].setZero();
    for (int i = 1; i < nj; ++i) {
      const pin::JointIndex parent = model.parents[static_cast<std::size_t>(i)];
      const pin::Motion vs(data.J.col(col[i]) * v[col[i]]);   // S_i v_i
      data.ov[i] = data.ov[parent] + vs;
      data.oa[i] = data.oa[parent] + data.ov[parent].cross(vs);  // ov_i x vs = ov_parent x vs
      const pin::Inertia& I = data.oinertias[i];
      data.of[i] = I * (data.oa[i] - model.gravity) + I.vxiv(data.ov[i]);
    }
    out.nle0.resize(model.nv);
    for (int i = nj - 1; i >= 1; --i) {
      out.nle0[col[i]] = data.J.col(col[i]).dot(data.of[i].toVector());
      const pin::JointIndex parent = model.parents[static_cast<std::size_t>(i)];
      if (parent > 0) data.of[parent] += data.of[i];
    }
    if (with_payload) drift(payload_fid, out.payload);
    for (std::size_t k = 0; k < brace_fids.size(); ++k) drift(brace_fids[k], out.brace[k]);
    last_v = v;
  }

  //! The classical acceleration at theta_ddot = 0 of the point r of a frame: the spatial
  //! acceleration of its body at r plus omega x (velocity of r).
  void drift(int fid, PointTerms& pt) const {
    const pin::JointIndex i = model.frames[static_cast<std::size_t>(fid)].parentJoint;
    const Vec3 w = data.ov[i].angular();
    const Vec3 vr = data.ov[i].linear() + w.cross(pt.r);
    pt.a0 = data.oa[i].linear() + data.oa[i].angular().cross(pt.r) + w.cross(vr);
  }
};

RigidBody::RigidBody(const std::string& model_text, int hand_fid, int payload_fid,
                     const std::vector<int>& brace_fids)
    : impl_(std::make_unique<Impl>()) {
  Impl& s = *impl_;
  load_model_text(s.model, model_text);
  const int nframes = static_cast<int>(s.model.nframes);
  auto check = [nframes](int fid, const std::string& name) {
    if (fid < 0 || fid >= nframes) {
      std::ostringstream m;
      m << "problem." << name << ": frame id " << fid << " is not in the model (0 to "
        << nframes - 1 << ")";
      throw std::invalid_argument(m.str());
    }
  };
  check(hand_fid, "hand_fid");
  check(payload_fid, "payload_fid");
  for (std::size_t k = 0; k < brace_fids.size(); ++k)
    check(brace_fids[k], "brace_fids[" + std::to_string(k) + "]");
  s.col.assign(static_cast<std::size_t>(s.model.njoints), -1);
  for (pin::JointIndex i = 1; i < static_cast<pin::JointIndex>(s.model.njoints); ++i) {
    const std::string kind = s.model.joints[i].shortname();
    if (s.model.joints[i].nv() != 1 || !supported_joint(kind))
      throw std::invalid_argument("problem.model: joint '" + s.model.names[i] + "' is a " + kind +
                                  "; the native core takes revolute, continuous and prismatic "
                                  "joints (one degree of freedom each)");
    s.col[i] = s.model.joints[i].idx_v();
  }
  s.data = pin::Data(s.model);
  s.data_ref = pin::Data(s.model);
  s.hand_fid = hand_fid;
  s.payload_fid = payload_fid;
  s.brace_fids = brace_fids;
}

RigidBody::~RigidBody() = default;

int RigidBody::nq() const { return impl_->model.nq; }
int RigidBody::nv() const { return impl_->model.nv; }
Vec3 RigidBody::gravity() const { return impl_->model.gravity.linear(); }

void RigidBody::compute(const Vec& q, const Vec& v, bool with_gravity, bool with_coriolis,
                        BodyTerms& out, bool with_payload) {
  Impl& s = *impl_;
  const bool same_q = s.last_out == &out && q == s.last_q && (!with_gravity || s.have_g) &&
                      (!with_payload || s.have_payload);
  const bool same_v = same_q && v == s.last_v && (!with_coriolis || s.have_coriolis);
  out.same_q = same_q;
  out.same_v = same_v;
  if (same_v) return;
  s.last_out = &out;
  if (!same_q) s.configure(q, with_gravity, with_payload, out);
  s.velocity(v, with_payload, out);
  s.have_coriolis = with_coriolis;
  if (with_coriolis)
    out.coriolis_T_v.noalias() =
        pin::computeCoriolisMatrix(s.model, s.data_ref, q, v).transpose() * v;
}

void RigidBody::positions(const Vec& q, Vec3& hand, std::vector<Vec3>& brace) {
  Impl& s = *impl_;
  pin::forwardKinematics(s.model, s.data_ref, q);
  auto at = [&s](int fid) {
    const pin::Frame& frame = s.model.frames[static_cast<std::size_t>(fid)];
    const pin::SE3& oMi = s.data_ref.oMi[frame.parentJoint];
    return Vec3(oMi.rotation() * frame.placement.translation() + oMi.translation());
  };
  hand = at(s.hand_fid);
  brace.resize(s.brace_fids.size());
  for (std::size_t k = 0; k < brace.size(); ++k) brace[k] = at(s.brace_fids[k]);
}

}  // namespace bracing
