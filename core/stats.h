// Distribution functions for the small-sample intervals and the outlier
// threshold: chi-square, Student t and Fisher F, with quantiles by bisection.
// Accurate to ~1e-12 in the probability, which is far more than intervals need.
#pragma once

namespace handclasp::stats {

// Regularised incomplete gamma P(a, x) and beta I_x(a, b).
double GammaP(double a, double x);
double BetaI(double a, double b, double x);

double ChiSquareCdf(double x, double dof);
double ChiSquareQuantile(double p, double dof);
// F(d1, d2) distribution; d2 = infinity is allowed (then it is chi2(d1)/d1).
double FCdf(double x, double d1, double d2);
double FQuantile(double p, double d1, double d2);
// Two-sided: the t with P(|T| <= t) = p, for dof degrees of freedom
// (dof = infinity gives the normal quantile).
double StudentTTwoSided(double p, double dof);

// Binomial(n, p): P(X <= k), and the smallest k with P(X <= k) >= level (how
// many of n good points chance alone puts beyond a threshold they each pass
// with probability 1 - p).
double BinomialCdf(int k, int n, double p);
int BinomialQuantile(double level, int n, double p);

}  // namespace handclasp::stats
