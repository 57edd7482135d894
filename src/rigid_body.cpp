#include "rigid_body.hpp"

#include <algorithm>
#include <sstream>
#include <stdexcept>

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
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
  explicit Impl(std::shared_ptr<const pin::Model> shared)
      : model_ptr(std::move(shared)), model(*model_ptr), data(model), data_ref(model) {}
  std::shared_ptr<const pin::Model> model_ptr;  // shared read-only by the runs of one model text
  const pin::Model& model;
  pin::Data data;
  pin::Data data_ref;  // computeCoriolisMatrix and positions() rewrite the kinematics
  int hand_fid = 0, payload_fid = 0;
  std::vector<int> brace_fids;
  std::vector<int> col;  // col[i]: the velocity index of joint i (one degree of freedom each)

  //! Body i at the current configuration, world frame: mass, centre of mass, rotational inertia
  //! about the centre of mass, and joint i's motion subspace (linear part at the world origin,
  //! angular part: Pinocchio's world joint Jacobian column).
  using Body = ChainJoint;
  ChainState st;
  std::vector<Body>& bodies = st.joints;  // indexed by joint, 0 is the universe
  // the velocity recursion's joint quantities (world frame, at the world origin): angular
  // velocity w, linear velocity vo, angular acceleration dw, linear acceleration ao (theta_ddot = 0,
  // no gravity); the force F and moment N about the origin each body's subtree exerts
  std::vector<Vec3>& w = st.w;
  std::vector<Vec3>& vo = st.vo;
  std::vector<Vec3>& dw = st.dw;
  std::vector<Vec3>& ao = st.ao;
  std::vector<Vec3> F, N;
  // the composite body of each joint's subtree about the world origin: mass, first moment
  // h = sum m c, inertia I_O = sum (I_c + m (|c|^2 1 - c c^T))
  std::vector<double> cm;
  std::vector<Vec3> ch;
  std::vector<Mat3> cI;

  // what the BodyTerms of the last compute() hold: its address, q, v and the parts computed
  const BodyTerms* last_out = nullptr;
  Vec last_q, last_v;
  bool have_g = false, have_payload = false, have_coriolis = false;
  std::vector<char> have_brace;  // the brace points whose J (and drift) the terms hold
  std::vector<char> all_braces;

  //! Position and linear LWA Jacobian of a frame (data.oMi and the world joint Jacobians data.J
  //! of computeJointJacobians are current): the velocity of the point r from joint j's world column
  //! (v_j at the world origin, omega_j) is v_j + omega_j x r, for the joints that support it.
  void place(int fid, PointTerms& out) {
    const pin::Frame& frame = model.frames[static_cast<std::size_t>(fid)];
    const pin::SE3& oMi = data.oMi[frame.parentJoint];
    out.joint = static_cast<int>(frame.parentJoint);
    out.r = oMi.rotation() * frame.placement.translation() + oMi.translation();
    out.J.setZero(3, model.nv);
    for (const pin::JointIndex j : model.supports[frame.parentJoint]) {
      if (j == 0) continue;
      const auto Sj = data.J.col(col[j]);
      out.J.col(col[j]) = Sj.head<3>() + Sj.tail<3>().cross(out.r);
    }
  }

  //! Position of a frame.
  Vec3 position(const pin::Data& d, int fid) const {
    const pin::Frame& frame = model.frames[static_cast<std::size_t>(fid)];
    const pin::SE3& oMi = d.oMi[frame.parentJoint];
    return oMi.rotation() * frame.placement.translation() + oMi.translation();
  }

  //! Configuration terms at q. Pinocchio's computeJointJacobians gives the placements oMi and
  //! the world joint Jacobians (the motion subspaces S_j); from the link inertias in the world
  //! frame the composite rigid-body algorithm (Featherstone, Sec. 6.2) in the world frame:
  //!   Y_j = the composite of the subtree of joint j (mass m, first moment h, inertia I_O),
  //!   F_j = Y_j S_j = (m s_v + s_w x h, h x s_v + I_O s_w)   (its momentum moving with S_j)
  //!   M_ij = S_i . F_j for the joints i that support j, plus the armature J_m on the diagonal
  //! (Pinocchio's crba does the same with spatial operators at twice the cost here;
  //! tests/test_native_rigid_body.py holds the two equal), g_j = -S_j . (m g_w, h x g_w), the
  //! frame positions and Jacobians. ``braces``: the brace points that need J.
  void configure(const Vec& q, bool with_gravity, bool with_payload,
                 const std::vector<char>& braces, BodyTerms& out) {
    pin::computeJointJacobians(model, data, q);
    const int nj = static_cast<int>(model.njoints);
    for (int i = 1; i < nj; ++i) {
      const pin::SE3& oMi = data.oMi[static_cast<std::size_t>(i)];
      const pin::Inertia& I = model.inertias[static_cast<std::size_t>(i)];
      Body& b = bodies[static_cast<std::size_t>(i)];
      b.m = I.mass();
      b.c = oMi.rotation() * I.lever() + oMi.translation();
      b.I.noalias() = oMi.rotation() * I.inertia().matrix() * oMi.rotation().transpose();
      b.sv = data.J.col(b.col).head<3>();
      b.sw = data.J.col(b.col).tail<3>();
      cm[i] = b.m;
      ch[i] = b.m * b.c;
      cI[i] = b.I + b.m * (b.c.squaredNorm() * Mat3::Identity() - b.c * b.c.transpose());
      st.m[i] = cm[i];
      st.h[i] = ch[i];
      st.Io[i] = cI[i];
    }
    for (int i = nj - 1; i >= 1; --i) {
      const int p = bodies[static_cast<std::size_t>(i)].parent;
      if (p == 0) continue;
      cm[p] += cm[i];
      ch[p] += ch[i];
      cI[p] += cI[i];
    }
    out.M0.resize(model.nv, model.nv);
    for (int j = 1; j < nj; ++j) {
      const Body& bj = bodies[static_cast<std::size_t>(j)];
      const Vec3 f = cm[j] * bj.sv + bj.sw.cross(ch[j]);
      const Vec3 n = ch[j].cross(bj.sv) + cI[j] * bj.sw;
      for (int i = j; i > 0; i = bodies[static_cast<std::size_t>(i)].parent) {
        const Body& bi = bodies[static_cast<std::size_t>(i)];
        out.M0(bi.col, bj.col) = out.M0(bj.col, bi.col) = bi.sv.dot(f) + bi.sw.dot(n);
      }
    }
    out.M0.diagonal() += model.armature;
    place(hand_fid, out.hand);
    if (with_payload) {
      place(payload_fid, out.payload);
    } else {
      out.payload.J.setZero(3, model.nv);
      out.payload.a0.setZero();
    }
    out.brace.resize(brace_fids.size());
    for (std::size_t k = 0; k < brace_fids.size(); ++k) {
      if (braces[k])
        place(brace_fids[k], out.brace[k]);
      else
        out.brace[k].r = position(data, brace_fids[k]);
      out.brace[k].joint =
          static_cast<int>(model.frames[static_cast<std::size_t>(brace_fids[k])].parentJoint);
    }
    if (with_gravity) {
      const Vec3 g = model.gravity.linear();
      out.g0.resize(model.nv);
      for (int j = 1; j < nj; ++j) {
        const Body& b = bodies[static_cast<std::size_t>(j)];
        out.g0[b.col] = -(b.sv.dot(cm[j] * g) + b.sw.dot(ch[j].cross(g)));
      }
    }
    last_q = q;
    have_g = with_gravity;
    have_payload = with_payload;
    have_brace = braces;
  }

  //! Velocity terms at v for the configuration of the last configure(): h + g by the recursive
  //! Newton-Euler algorithm at theta_ddot = 0 (Featherstone, Rigid Body Dynamics Algorithms,
  //! Sec. 5.3) in the world frame, every motion at the world origin, each body's forces from its
  //! centre of mass c, mass m, inertia I_c (joint i's motion subspace (s_v, s_w), qd = v_i):
  //!   w_i = w_p + s_w qd,  vo_i = vo_p + s_v qd,
  //!   dw_i = dw_p + w_p x s_w qd,  ao_i = ao_p + vo_p x s_w qd + w_p x s_v qd
  //!   a_c = ao_i + dw_i x c + w_i x (vo_i + w_i x c)     (the centre of mass, classical)
  //!   F_i = m (a_c - g_w),  N_i = I_c dw_i + w_i x I_c w_i + c x F_i   (about the origin)
  //!   nle_i = s_v . sum_{subtree} F + s_w . sum_{subtree} N
  //! (Pinocchio's nonLinearEffects does the same in the joint frames, with the joint models'
  //! calc again: tests/test_native_rigid_body.py holds the two equal). The point drifts follow
  //! from the joints' w, vo, dw, ao.
  void velocity(const Vec& v, bool with_payload, BodyTerms& out) {
    const int nj = static_cast<int>(model.njoints);
    const Vec3 g = model.gravity.linear();
    for (int i = 1; i < nj; ++i) {
      const Body& b = bodies[static_cast<std::size_t>(i)];
      const int p = b.parent;
      const double qd = v[b.col];
      const Vec3 ws = b.sw * qd, vs = b.sv * qd;
      w[i] = w[p] + ws;
      vo[i] = vo[p] + vs;
      dw[i] = dw[p] + w[p].cross(ws);
      ao[i] = ao[p] + vo[p].cross(ws) + w[p].cross(vs);
      const Vec3 vc = vo[i] + w[i].cross(b.c);
      const Vec3 ac = ao[i] + dw[i].cross(b.c) + w[i].cross(vc);
      F[i] = b.m * (ac - g);
      N[i] = b.I * dw[i] + w[i].cross(b.I * w[i]) + b.c.cross(F[i]);
    }
    out.nle0.resize(model.nv);
    for (int i = nj - 1; i >= 1; --i) {
      const Body& b = bodies[static_cast<std::size_t>(i)];
      out.nle0[b.col] = b.sv.dot(F[i]) + b.sw.dot(N[i]);
      if (b.parent > 0) {
        F[b.parent] += F[i];
        N[b.parent] += N[i];
      }
    }
    if (with_payload) drift(payload_fid, out.payload);
    for (std::size_t k = 0; k < brace_fids.size(); ++k)
      if (have_brace[k]) drift(brace_fids[k], out.brace[k]);
    last_v = v;
  }

  //! The classical acceleration at theta_ddot = 0 of the point r of a frame: the acceleration of
  //! its body's point r plus w x (velocity of r).
  void drift(int fid, PointTerms& pt) const {
    const pin::JointIndex i = model.frames[static_cast<std::size_t>(fid)].parentJoint;
    const Vec3 vr = vo[i] + w[i].cross(pt.r);
    pt.a0 = ao[i] + dw[i].cross(pt.r) + w[i].cross(vr);
  }
};

RigidBody::RigidBody(const std::string& model_text, int hand_fid, int payload_fid,
                     const std::vector<int>& brace_fids)
    : impl_(std::make_unique<Impl>(shared_model(model_text))) {
  Impl& s = *impl_;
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
  const std::size_t nj = static_cast<std::size_t>(s.model.njoints);
  s.bodies.assign(nj, Impl::Body());
  for (pin::JointIndex i = 1; i < nj; ++i) {
    s.bodies[i].col = s.col[i];
    s.bodies[i].parent = static_cast<int>(s.model.parents[i]);
  }
  for (auto* vec : {&s.w, &s.vo, &s.dw, &s.ao, &s.F, &s.N, &s.ch}) vec->assign(nj, Vec3::Zero());
  s.cm.assign(nj, 0.0);
  s.st.m.assign(nj, 0.0);
  s.st.h.assign(nj, Vec3::Zero());
  s.st.Io.assign(nj, Mat3::Zero());
  s.st.gravity = s.model.gravity.linear();
  s.cI.assign(nj, Mat3::Zero());
  s.hand_fid = hand_fid;
  s.payload_fid = payload_fid;
  s.brace_fids = brace_fids;
  s.all_braces.assign(brace_fids.size(), 1);
}

RigidBody::~RigidBody() = default;

int RigidBody::nq() const { return impl_->model.nq; }
int RigidBody::nv() const { return impl_->model.nv; }
const ChainState& RigidBody::chain() const { return impl_->st; }

Vec3 RigidBody::gravity() const { return impl_->model.gravity.linear(); }

void RigidBody::compute(const Vec& q, const Vec& v, bool with_gravity, bool with_coriolis,
                        BodyTerms& out, bool with_payload, const std::vector<char>* braces) {
  Impl& s = *impl_;
  const std::vector<char>& need = braces != nullptr ? *braces : s.all_braces;
  bool have_braces = s.have_brace.size() == need.size();
  for (std::size_t k = 0; have_braces && k < need.size(); ++k)
    have_braces = !need[k] || s.have_brace[k];
  const bool same_q = s.last_out == &out && q == s.last_q && (!with_gravity || s.have_g) &&
                      (!with_payload || s.have_payload) && have_braces;
  const bool same_v = same_q && v == s.last_v && (!with_coriolis || s.have_coriolis);
  out.same_q = same_q;
  out.same_v = same_v;
  if (same_v) return;
  s.last_out = &out;
  if (!same_q) s.configure(q, with_gravity, with_payload, need, out);
  s.velocity(v, with_payload, out);
  s.have_coriolis = with_coriolis;
  if (with_coriolis)
    out.coriolis_T_v.noalias() =
        pin::computeCoriolisMatrix(s.model, s.data_ref, q, v).transpose() * v;
}

void RigidBody::positions(const Vec& q, Vec3& hand, std::vector<Vec3>& brace) {
  Impl& s = *impl_;
  pin::forwardKinematics(s.model, s.data_ref, q);
  hand = s.position(s.data_ref, s.hand_fid);
  brace.resize(s.brace_fids.size());
  for (std::size_t k = 0; k < brace.size(); ++k) brace[k] = s.position(s.data_ref, s.brace_fids[k]);
}

}  // namespace bracing
