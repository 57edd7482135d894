#include "derivatives.hpp"

#include <algorithm>

#include <Eigen/Geometry>

namespace bracing {

namespace {

inline Motion cross(const Motion& a, const Motion& b) {
  return {a.w.cross(b.w), a.w.cross(b.v) + a.v.cross(b.w)};
}
inline Force cross_force(const Motion& a, const Force& b) {
  return {a.w.cross(b.n) + a.v.cross(b.f), a.w.cross(b.f)};
}
inline double dot(const Motion& a, const Force& b) { return a.w.dot(b.n) + a.v.dot(b.f); }
inline Motion screw(const ChainJoint& j) { return {j.sw, j.sv}; }

//! The spatial inertia (m, h = m c, I_O about the origin) applied to a motion.
inline Force inertia(double m, const Vec3& h, const Mat3& Io, const Motion& x) {
  return {Io * x.w + h.cross(x.v), m * x.v - h.cross(x.w)};
}
//! B = (V x*) I - I (V x) applied to a motion (B11, b12 as in rigid-body notes) and B^T S.
inline Force bmat(const Mat3& B11, const Vec3& b12, const Motion& x) {
  return {B11 * x.w + b12.cross(x.v), -b12.cross(x.w)};
}
inline Force bmat_t(const Mat3& B11, const Vec3& b12, const Motion& s) {
  return {B11.transpose() * s.w + b12.cross(s.v), -b12.cross(s.w)};
}
inline Force operator+(const Force& a, const Force& b) { return {a.n + b.n, a.f + b.f}; }
inline Force operator-(const Force& a, const Force& b) { return {a.n - b.n, a.f - b.f}; }
inline Motion operator-(const Motion& a, const Motion& b) { return {a.w - b.w, a.v - b.v}; }
inline Force scaled(double s, const Force& a) { return {s * a.n, s * a.f}; }

}  // namespace

void point_path(const ChainState& chain, int joint, const Vec3& r, PointPath& pt) {
  if (pt.path.empty() || pt.path.back() != joint) {  // the path is fixed: built once
    pt.path.clear();
    for (int j = joint; j > 0; j = chain.joints[static_cast<std::size_t>(j)].parent)
      pt.path.push_back(j);
    std::reverse(pt.path.begin(), pt.path.end());
  }
  pt.r = r;
  pt.u.resize(pt.path.size());
  for (std::size_t a = 0; a < pt.path.size(); ++a) {
    const ChainJoint& J = chain.joints[static_cast<std::size_t>(pt.path[a])];
    pt.u[a] = J.sv + J.sw.cross(r);
  }
}

void jx_dq(const ChainState& chain, const PointPath& pt, const Vec& x, Mat3X& out) {
  const int d = static_cast<int>(pt.path.size());
  out.setZero(3, x.size());
  Vec3 suffix = Vec3::Zero();
  // pass 1 (backward): store the suffix sums in the output columns, pass 2 finishes them
  for (int a = d - 1; a >= 0; --a) {
    const ChainJoint& J = chain.joints[static_cast<std::size_t>(pt.path[a])];
    suffix += x[J.col] * pt.u[a];
    out.col(J.col) = suffix;
  }
  Vec3 prefix = Vec3::Zero();
  for (int a = 0; a < d; ++a) {
    const ChainJoint& J = chain.joints[static_cast<std::size_t>(pt.path[a])];
    const Vec3 U = out.col(J.col);
    out.col(J.col) = prefix.cross(pt.u[a]) + J.sw.cross(U);
    prefix += x[J.col] * J.sw;
  }
}

void drift_dq(const ChainState& chain, const PointPath& pt, const Vec& qd, Mat3X& out) {
  const int d = static_cast<int>(pt.path.size());
  out.setZero(3, qd.size());
  // suffix sums P_k = sum_{l>=k} qd_l a_l x u_l and U_k = sum_{l>=k} qd_l u_l
  thread_local std::vector<Vec3> P, U, A;
  P.resize(d);
  U.resize(d);
  A.resize(d);
  Vec3 Ps = Vec3::Zero(), Us = Vec3::Zero();
  for (int a = d - 1; a >= 0; --a) {
    const int j = pt.path[a];
    const ChainJoint& J = chain.joints[static_cast<std::size_t>(j)];
    A[a] = chain.w[static_cast<std::size_t>(J.parent)] + chain.w[static_cast<std::size_t>(j)];
    const double v = qd[J.col];
    Ps += v * A[a].cross(pt.u[a]);
    Us += v * pt.u[a];
    P[a] = Ps;
    U[a] = Us;
  }
  Mat3 Q = Mat3::Zero();
  double c = 0.0;
  for (int a = 0; a < d; ++a) {
    const int j = pt.path[a];
    const ChainJoint& J = chain.joints[static_cast<std::size_t>(j)];
    const Vec3& wp = chain.w[static_cast<std::size_t>(J.parent)];
    out.col(J.col) = Q * pt.u[a] - c * pt.u[a] + J.sw.cross(P[a]) -
                     2.0 * J.sw.cross(wp).cross(U[a]);
    const double v = qd[J.col];
    Q.noalias() += (v * J.sw) * A[a].transpose();
    c += v * A[a].dot(J.sw);
  }
}

void jtf_dq(const ChainState& chain, const PointPath& pt, const Vec3& F, double scale, Mat& out) {
  const int d = static_cast<int>(pt.path.size());
  for (int b = 0; b < d; ++b) {
    const ChainJoint& Jb = chain.joints[static_cast<std::size_t>(pt.path[b])];
    const Vec3 t = scale * pt.u[b].cross(F);
    for (int a = 0; a < b; ++a) {
      const ChainJoint& Ja = chain.joints[static_cast<std::size_t>(pt.path[a])];
      const double g = Ja.sw.dot(t);
      out(Ja.col, Jb.col) += g;
      out(Jb.col, Ja.col) += g;
    }
    out(Jb.col, Jb.col) += Jb.sw.dot(t);
  }
}

void InertiaTree::build(const ChainState& chain, const PointMass& payload) {
  const std::size_t N = chain.joints.size();
  const bool point = payload.m != 0.0 && payload.joint > 0;
  if (point) {  // the payload's body with the point mass, the others as the chain's
    own_m = chain.m;
    own_h = chain.h;
    own_Io = chain.Io;
    const std::size_t b = static_cast<std::size_t>(payload.joint);
    const Vec3& r = payload.r;
    own_m[b] += payload.m;
    own_h[b] += payload.m * r;
    own_Io[b] += payload.m * (r.squaredNorm() * Mat3::Identity() - r * r.transpose());
  }
  m_ = point ? &own_m : &chain.m;
  h_ = point ? &own_h : &chain.h;
  Io_ = point ? &own_Io : &chain.Io;
  mc.resize(N);
  hc.resize(N);
  Ioc.resize(N);
  for (std::size_t i = 0; i < N; ++i) {
    mc[i] = (*m_)[i];
    hc[i] = (*h_)[i];
    Ioc[i] = (*Io_)[i];
  }
  for (std::size_t i = N - 1; i >= 1; --i) {
    const std::size_t p = static_cast<std::size_t>(chain.joints[i].parent);
    if (p == 0) continue;
    mc[p] += mc[i];
    hc[p] += hc[i];
    Ioc[p] += Ioc[i];
  }
  IS.resize(N);
  for (std::size_t k = 1; k < N; ++k) IS[k] = inertia(mc[k], hc[k], Ioc[k], screw(chain.joints[k]));
}

void static_derivative(const ChainState& chain, const InertiaTree& T, const Vec* a, bool gravity,
                       double scale, Mat& out, PassScratch& s) {
  const std::size_t N = chain.joints.size();
  s.wA.resize(N);
  s.vA.resize(N);
  s.F.resize(N);
  s.Phi.resize(N);
  s.X.resize(N);
  s.wA[0].setZero();
  s.vA[0] = gravity ? Vec3(-chain.gravity) : Vec3::Zero();
  for (std::size_t i = 1; i < N; ++i) {
    const ChainJoint& J = chain.joints[i];
    const std::size_t P = static_cast<std::size_t>(J.parent);
    Vec3 wA = s.wA[P], vA = s.vA[P];
    if (a != nullptr) {
      const double ai = (*a)[J.col];
      wA += ai * J.sw;
      vA += ai * J.sv;
    }
    s.wA[i] = wA;
    s.vA[i] = vA;
    s.F[i] = inertia(T.m(i), T.h(i), T.Io(i), {wA, vA});
  }
  for (std::size_t i = N - 1; i >= 1; --i) {
    const std::size_t p = static_cast<std::size_t>(chain.joints[i].parent);
    if (p != 0) s.F[p] = s.F[p] + s.F[i];
  }
  for (std::size_t k = 1; k < N; ++k) {
    const ChainJoint& J = chain.joints[k];
    const std::size_t P = static_cast<std::size_t>(J.parent);
    const Motion S = screw(J);
    const Motion Y = cross(S, Motion{s.wA[P], s.vA[P]});
    s.X[k] = Y;
    s.Phi[k] = cross_force(S, s.F[k]) - inertia(T.mc[k], T.hc[k], T.Ioc[k], Y);
  }
  for (std::size_t k = 1; k < N; ++k) {
    const ChainJoint& Jk = chain.joints[k];
    const Force& ISk = T.IS[k];
    const Force& Phik = s.Phi[k];
    for (int j = static_cast<int>(k); j > 0; j = chain.joints[static_cast<std::size_t>(j)].parent) {
      const std::size_t Jn = static_cast<std::size_t>(j);
      const ChainJoint& Jj = chain.joints[Jn];
      out(Jk.col, Jj.col) -= scale * dot(s.X[Jn], ISk);
      if (Jn != k) out(Jj.col, Jk.col) += scale * (Jj.sw.dot(Phik.n) + Jj.sv.dot(Phik.f));
    }
  }
}

void rnea_derivatives(const ChainState& chain, const InertiaTree& T, const Vec* a, double scale,
                      Mat& dq, Mat& dv, PassScratch& s) {
  const std::size_t N = chain.joints.size();
  s.wA.resize(N);
  s.vA.resize(N);
  s.F.resize(N);
  s.H.resize(N);
  s.Phi.resize(N);
  s.Psi.resize(N);
  s.SH.resize(N);
  s.BS.resize(N);
  s.X.resize(N);
  s.Z.resize(N);
  s.B11.resize(N);
  s.b12.resize(N);
  s.wA[0].setZero();
  s.vA[0] = -chain.gravity;
  // per body: spatial acceleration minus a_g, momentum h = I V, force f = I (A - a_g) + V x* h,
  // and B = (V x*) I - I (V x) as (B11, b12)
  for (std::size_t i = 1; i < N; ++i) {
    const ChainJoint& J = chain.joints[i];
    const std::size_t P = static_cast<std::size_t>(J.parent);
    Vec3 wA = s.wA[P] + (chain.dw[i] - chain.dw[P]);
    Vec3 vA = s.vA[P] + (chain.ao[i] - chain.ao[P]);
    if (a != nullptr) {
      const double ai = (*a)[J.col];
      wA += ai * J.sw;
      vA += ai * J.sv;
    }
    s.wA[i] = wA;
    s.vA[i] = vA;
    const double m = T.m(i);
    const Vec3& h = T.h(i);
    const Mat3& Io = T.Io(i);
    const Vec3& w = chain.w[i];
    const Vec3& vo = chain.vo[i];
    const Force mom = inertia(m, h, Io, {w, vo});
    s.H[i] = mom;
    s.F[i] = inertia(m, h, Io, {wA, vA}) + cross_force({w, vo}, mom);
    // B11 = w^ Io - Io w^ - (h vo^T + vo h^T) + 2 (h . vo) 1
    Mat3 W;
    W << 0.0, -w.z(), w.y(), w.z(), 0.0, -w.x(), -w.y(), w.x(), 0.0;
    const Mat3 WI = W * Io;  // Io symmetric: Io W = -(W Io)^T
    const Mat3 hv = h * vo.transpose();
    s.B11[i] = WI + WI.transpose() - hv - hv.transpose();
    s.B11[i].diagonal().array() += 2.0 * h.dot(vo);
    s.b12[i] = w.cross(h) + m * vo;
  }
  for (std::size_t i = N - 1; i >= 1; --i) {
    const std::size_t p = static_cast<std::size_t>(chain.joints[i].parent);
    if (p == 0) continue;
    s.F[p] = s.F[p] + s.F[i];
    s.H[p] = s.H[p] + s.H[i];
    s.B11[p] += s.B11[i];
    s.b12[p] += s.b12[i];
  }
  for (std::size_t k = 1; k < N; ++k) {
    const ChainJoint& J = chain.joints[k];
    const std::size_t P = static_cast<std::size_t>(J.parent);
    const Motion S = screw(J);
    const Motion Vp{chain.w[P], chain.vo[P]};
    const Motion Y = cross(S, Motion{s.wA[P], s.vA[P]});
    const Motion Z = cross(S, Vp);
    const Motion X = Y - cross(Z, Vp);
    s.Z[k] = Z;
    s.X[k] = X;
    s.SH[k] = cross_force(S, s.H[k]);
    s.BS[k] = bmat_t(s.B11[k], s.b12[k], S);
    s.Phi[k] = cross_force(S, s.F[k]) - inertia(T.mc[k], T.hc[k], T.Ioc[k], X) -
               cross_force(Z, s.H[k]) - bmat(s.B11[k], s.b12[k], Z);
    s.Psi[k] = bmat(s.B11[k], s.b12[k], S) + s.SH[k] -
               scaled(2.0, inertia(T.mc[k], T.hc[k], T.Ioc[k], Z));
  }
  for (std::size_t k = 1; k < N; ++k) {
    const ChainJoint& Jk = chain.joints[k];
    const Force& IS = T.IS[k];
    const Force Q = s.SH[k] - s.BS[k];   // (SH - BS) . Z_j
    const Force R = s.BS[k] - s.SH[k];   // (BS - SH) . S_j
    for (int j = static_cast<int>(k); j > 0; j = chain.joints[static_cast<std::size_t>(j)].parent) {
      const std::size_t Jn = static_cast<std::size_t>(j);
      const ChainJoint& Jj = chain.joints[Jn];
      const Motion Sj = screw(Jj);
      // column j an ancestor-or-self of row k
      dq(Jk.col, Jj.col) += scale * (dot(s.Z[Jn], Q) - dot(s.X[Jn], IS));
      dv(Jk.col, Jj.col) += scale * (dot(Sj, R) - 2.0 * dot(s.Z[Jn], IS));
      if (Jn == k) continue;
      // row j a strict ancestor of column k
      dq(Jj.col, Jk.col) += scale * dot(Sj, s.Phi[k]);
      dv(Jj.col, Jk.col) += scale * dot(Sj, s.Psi[k]);
    }
  }
}

void coriolis_t_derivatives(const ChainState& chain, const InertiaTree& T, Vec& c, double scale,
                            Mat& dq, Mat& dv, PassScratch& s) {
  const std::size_t N = chain.joints.size();
  s.H.resize(N);
  s.Z.resize(N);
  s.SH.resize(N);
  s.BS.resize(N);  // I^c Z
  for (std::size_t i = 1; i < N; ++i)
    s.H[i] = inertia(T.m(i), T.h(i), T.Io(i), {chain.w[i], chain.vo[i]});
  for (std::size_t i = N - 1; i >= 1; --i) {
    const std::size_t p = static_cast<std::size_t>(chain.joints[i].parent);
    if (p != 0) s.H[p] = s.H[p] + s.H[i];
  }
  c.resize(dq.rows());
  for (std::size_t k = 1; k < N; ++k) {
    const ChainJoint& J = chain.joints[k];
    const std::size_t P = static_cast<std::size_t>(J.parent);
    const Motion S = screw(J);
    s.Z[k] = cross(S, Motion{chain.w[P], chain.vo[P]});
    s.SH[k] = cross_force(S, s.H[k]);
    s.BS[k] = inertia(T.mc[k], T.hc[k], T.Ioc[k], s.Z[k]);
    c[J.col] = -dot(s.Z[k], s.H[k]);
  }
  for (std::size_t k = 1; k < N; ++k) {
    const ChainJoint& Jk = chain.joints[k];
    const Force ISH = s.BS[k] - s.SH[k];  // IZ_k - SH_k
    for (int j = static_cast<int>(k); j > 0; j = chain.joints[static_cast<std::size_t>(j)].parent) {
      const std::size_t Jn = static_cast<std::size_t>(j);
      const ChainJoint& Jj = chain.joints[Jn];
      dq(Jk.col, Jj.col) += scale * dot(s.Z[Jn], ISH);
      dv(Jk.col, Jj.col) -= scale * dot(screw(Jj), ISH);
      if (Jn == k) continue;
      dq(Jj.col, Jk.col) += scale * dot(s.Z[Jn], ISH);
      dv(Jj.col, Jk.col) -= scale * dot(s.Z[Jn], T.IS[k]);
    }
  }
}

}  // namespace bracing
