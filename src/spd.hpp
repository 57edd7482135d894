// The inverse of a symmetric positive definite matrix (the mass matrix M(m) of Eq. 20) for the
// products with it: B^T = M^-1 Cq^T, theta_ddot, the Jacobian's solves. For the few joints of an
// arm (n <= 8) M^-1 is formed explicitly by a Cholesky inverse unrolled at compile time, and every
// use is a product. For a larger tree M = L L^T is kept and applied by triangular solves
// (n^2 per column, after n^3/6 for the factor instead of n^3/2 for the inverse): the
// evaluations use a few columns; M^-1 is formed, once per factor, only when a product asks for
// many columns (the Jacobian's, at a step's end).
#pragma once

#include "problem.hpp"

namespace bracing {

class SpdInverse {
 public:
  //! The largest n whose inverse is formed explicitly at every factor().
  static constexpr int kExplicitMax = 8;

  //! Factors M (n, n); false when M is not positive definite (or not finite).
  bool factor(const Mat& M);
  //! x = M^-1 b.
  void apply(const Vec& b, Vec& x) const;
  //! X = M^-1 B (B with many columns: through the explicit inverse, formed once per factor).
  void apply(const Mat& B, Mat& X) const;
  //! M^-1 itself (formed on the first call after factor() for n > kExplicitMax).
  const Mat& matrix() const;
  int size() const { return n_; }

 private:
  void solve_in_place(double* x) const;  //!< x <- L^-T L^-1 x
  int n_ = 0;
  Mat L_;                       //!< the Cholesky factor (lower), n > kExplicitMax
  mutable Mat inv_;             //!< M^-1
  mutable bool have_inv_ = false;
};

}  // namespace bracing
