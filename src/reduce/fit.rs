//! Weighted nonlinear least-squares fits of the constitutive laws used by granjet.
//!
//! Three laws are supported (see [`Law`]): the equation of state
//! `y = c - a x^(2/alpha)`, the `mu(I)` law `y = mu_s + (mu_max - mu_s)/(1 + I0/x)`
//! and a power-law friction `y = mu_s + b x^beta` (optionally with `mu_s` held fixed).
//!
//! # Method
//!
//! The objective is `chi^2 = sum_i ((y_i - f(x_i; p))/sigma_i)^2`.
//!
//! 1. **Starting values** are found without any user guess: every law is linear in two
//!    of its parameters once the remaining (nonlinear) parameter is fixed. The nonlinear
//!    parameter is scanned over a fixed log-spaced grid, the weighted linear least-squares
//!    problem is solved (Householder QR) at every grid node, and the node with the lowest
//!    `chi^2` is kept.
//! 2. **Refinement** of all parameters together uses the Levenberg–Marquardt
//!    implementation of the `levenberg-marquardt` crate with an analytic Jacobian.
//! 3. **Uncertainties**: the crate gives none, so they are computed here from the
//!    weighted Jacobian `J` (rows divided by `sigma_i`) at the solution:
//!    `C = (J^T W J)^(-1) * chi^2_red` with `W = diag(1/sigma_i^2)` and
//!    `chi^2_red = chi^2/(n - p)`. The covariance is therefore **scaled by the reduced
//!    chi-square**: the reported errors reflect the actual scatter of the data around the
//!    fitted curve, and are invariant under a common rescaling of all `sigma_i` (only
//!    the relative weights matter). The errors are `sqrt(C_kk)`.
//!
//! Everything is deterministic: fixed grids, no randomness, no hashing, no threads.

use std::fmt;

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DMatrix, DVector, Dyn, Owned};

/// One data point: abscissa `x`, ordinate `y`, and the standard error of `y`.
///
/// `x` and `y` must be finite, `x > 0` (all laws contain powers or ratios of `x`),
/// and `sigma` must be finite and strictly positive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Point {
    /// Abscissa (e.g. inertial number `I` or pressure-like variable); must be `> 0`.
    pub x: f64,
    /// Ordinate (e.g. packing fraction or effective friction).
    pub y: f64,
    /// One-sigma standard error of `y`; finite and `> 0`.
    pub sigma: f64,
}

/// The law to fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Law {
    /// Equation of state `y = c - a x^(2/alpha)`; parameters `(c, a, alpha)`
    /// (`c` is the jamming packing fraction `phi_T` or `phi_s`).
    Eos,
    /// `mu(I)` law `y = mu_s + (mu_max - mu_s)/(1 + I0/x)`; parameters `(mu_s, mu_max, I0)`.
    MuI,
    /// Power-law friction `y = mu_s + b x^beta`; parameters `(mu_s, b, beta)`.
    /// With `mu_s_fixed = Some(v)`, `mu_s` is held at `v` and the parameters are `(b, beta)`.
    MuPower {
        /// If `Some(v)`, `mu_s` is not fitted but fixed to `v`.
        mu_s_fixed: Option<f64>,
    },
}

impl Law {
    /// Short machine-readable name: `"eos"`, `"mu_i"` or `"mu_power"` (both variants).
    pub fn name(&self) -> &'static str {
        match self {
            Law::Eos => "eos",
            Law::MuI => "mu_i",
            Law::MuPower { .. } => "mu_power",
        }
    }

    /// Human-readable formula of the law.
    pub fn formula(&self) -> &'static str {
        match self {
            Law::Eos => "y = c - a x^(2/alpha)",
            Law::MuI => "y = mu_s + (mu_max - mu_s)/(1 + I0/x)",
            Law::MuPower { mu_s_fixed: None } => "y = mu_s + b x^beta",
            Law::MuPower {
                mu_s_fixed: Some(_),
            } => "y = mu_s + b x^beta (mu_s fixed)",
        }
    }

    /// Names of the fitted parameters, in the order used by `params`.
    pub fn param_names(&self) -> Vec<&'static str> {
        match self {
            Law::Eos => vec!["c", "a", "alpha"],
            Law::MuI => vec!["mu_s", "mu_max", "I0"],
            Law::MuPower { mu_s_fixed: None } => vec!["mu_s", "b", "beta"],
            Law::MuPower {
                mu_s_fixed: Some(_),
            } => vec!["b", "beta"],
        }
    }

    /// Number of fitted parameters `p`.
    pub fn n_params(&self) -> usize {
        match self {
            Law::MuPower {
                mu_s_fixed: Some(_),
            } => 2,
            _ => 3,
        }
    }

    /// Evaluate the law at `x` with parameters `params` (in the order of
    /// [`Law::param_names`]). Panics if `params` has the wrong length.
    pub fn eval(&self, params: &[f64], x: f64) -> f64 {
        assert_eq!(params.len(), self.n_params(), "wrong number of parameters");
        match *self {
            Law::Eos => params[0] - params[1] * x.powf(2.0 / params[2]),
            Law::MuI => params[0] + (params[1] - params[0]) * x / (x + params[2]),
            Law::MuPower { mu_s_fixed: None } => params[0] + params[1] * x.powf(params[2]),
            Law::MuPower {
                mu_s_fixed: Some(m),
            } => m + params[0] * x.powf(params[1]),
        }
    }

    /// Model value and gradient with respect to the parameters at `x`.
    fn value_grad(&self, p: &[f64], x: f64, grad: &mut [f64]) -> f64 {
        match *self {
            Law::Eos => {
                let (c, a, al) = (p[0], p[1], p[2]);
                let t = x.powf(2.0 / al);
                grad[0] = 1.0;
                grad[1] = -t;
                // d/dalpha of -a x^(2/alpha) = 2 a x^(2/alpha) ln(x) / alpha^2
                grad[2] = 2.0 * a * t * x.ln() / (al * al);
                c - a * t
            }
            Law::MuI => {
                let (ms, mm, i0) = (p[0], p[1], p[2]);
                let s = x + i0;
                let h = x / s;
                grad[0] = 1.0 - h;
                grad[1] = h;
                grad[2] = -(mm - ms) * x / (s * s);
                ms + (mm - ms) * h
            }
            Law::MuPower { mu_s_fixed: None } => {
                let (ms, b, be) = (p[0], p[1], p[2]);
                let t = x.powf(be);
                grad[0] = 1.0;
                grad[1] = t;
                grad[2] = b * t * x.ln();
                ms + b * t
            }
            Law::MuPower {
                mu_s_fixed: Some(m),
            } => {
                let (b, be) = (p[0], p[1]);
                let t = x.powf(be);
                grad[0] = t;
                grad[1] = b * t * x.ln();
                m + b * t
            }
        }
    }
}

/// Result of a fit.
#[derive(Debug, Clone, PartialEq)]
pub struct FitResult {
    /// Law name, `"eos"`, `"mu_i"` or `"mu_power"`.
    pub law: &'static str,
    /// Human-readable formula, e.g. `"y = c - a x^(2/alpha)"`.
    pub formula: &'static str,
    /// Parameter names, e.g. `("c", "a", "alpha")`.
    pub names: Vec<&'static str>,
    /// Best-fit parameter values, same order as `names`.
    pub params: Vec<f64>,
    /// One-sigma errors `sqrt(C_kk)`, where the covariance `C = (J^T W J)^(-1) * chi^2_red`
    /// is scaled by the reduced chi-square.
    pub errors: Vec<f64>,
    /// The scaled covariance matrix `C` (row-major, `p x p`).
    pub covariance: Vec<Vec<f64>>,
    /// Parameters held fixed during the fit, as `(name, value)` (e.g. `("mu_s", 0.0)`).
    pub fixed: Vec<(&'static str, f64)>,
    /// `chi^2 = sum ((y - f)/sigma)^2` at the solution.
    pub chi2: f64,
    /// Degrees of freedom `n - p`.
    pub dof: usize,
    /// `chi^2 / dof`.
    pub reduced_chi2: f64,
    /// Number of data points `n`.
    pub points: usize,
    /// Number of residual evaluations performed by Levenberg–Marquardt
    /// (the starting-value grid scan is not counted).
    pub evaluations: usize,
}

impl FitResult {
    /// Evaluate the fitted curve at `x`. `law` must be the law that produced this result.
    pub fn eval(&self, law: &Law, x: f64) -> f64 {
        law.eval(&self.params, x)
    }
}

/// Reasons a fit can fail.
#[derive(Debug, Clone, PartialEq)]
pub enum FitError {
    /// Fewer than `p + 1` points were given.
    TooFewPoints {
        /// Minimum number of points required (`p + 1`).
        need: usize,
        /// Number of points given.
        got: usize,
    },
    /// A point is invalid (non-finite value, `x <= 0`, or `sigma <= 0`).
    BadPoint {
        /// Index of the offending point in the input slice.
        index: usize,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// Levenberg–Marquardt terminated unsuccessfully (or produced non-finite values);
    /// the string carries the crate's termination reason.
    NoConvergence(String),
    /// `J^T W J` at the solution (or every starting-value sub-problem) is singular:
    /// the parameters are not determined by the data.
    Singular,
}

impl fmt::Display for FitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FitError::TooFewPoints { need, got } => {
                write!(f, "too few points for fit: need at least {need}, got {got}")
            }
            FitError::BadPoint { index, reason } => write!(f, "bad data point {index}: {reason}"),
            FitError::NoConvergence(r) => write!(f, "Levenberg-Marquardt did not converge: {r}"),
            FitError::Singular => write!(f, "singular normal matrix: parameters undetermined"),
        }
    }
}

impl std::error::Error for FitError {}

/// Weighted linear least squares: minimise `sum_i ((y_i - sum_k c_k B_k(x_i))/sigma_i)^2`.
///
/// `basis` holds the `k` basis columns, each of length `n` (= `y.len()` = `sigma.len()`).
/// Solved by Householder QR of the weighted design matrix (no normal equations).
/// Returns the coefficients and the `chi^2`, or `None` if the design matrix is
/// numerically rank deficient or the result is not finite.
pub fn linear_fit_weighted(
    basis: &[Vec<f64>],
    y: &[f64],
    sigma: &[f64],
) -> Option<(Vec<f64>, f64)> {
    let n = y.len();
    let k = basis.len();
    if k == 0 || n < k || sigma.len() != n || basis.iter().any(|b| b.len() != n) {
        return None;
    }
    let a = DMatrix::from_fn(n, k, |i, j| basis[j][i] / sigma[i]);
    let b = DVector::from_fn(n, |i, _| y[i] / sigma[i]);
    let qr = a.clone().qr();
    let r = qr.r();
    let rmax = (0..k).map(|j| r[(j, j)].abs()).fold(0.0, f64::max);
    if !(rmax.is_finite() && rmax > 0.0) || (0..k).any(|j| r[(j, j)].abs() <= 1e-12 * rmax) {
        return None;
    }
    let qtb = qr.q().transpose() * &b;
    let c = r.solve_upper_triangular(&qtb)?;
    let chi2 = (&a * &c - &b).norm_squared();
    if !chi2.is_finite() || c.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some((c.iter().copied().collect(), chi2))
}

/// `m` log-spaced values from `lo` to `hi` inclusive.
fn log_grid(lo: f64, hi: f64, m: usize) -> impl Iterator<Item = f64> {
    let (l0, l1) = (lo.ln(), hi.ln());
    (0..m).map(move |i| (l0 + (l1 - l0) * i as f64 / (m - 1) as f64).exp())
}

const GRID_NODES: usize = 161;

/// Grid scan over the nonlinear parameter with a weighted linear solve at each node.
fn starting_values(law: &Law, pts: &[Point]) -> Option<Vec<f64>> {
    let xs: Vec<f64> = pts.iter().map(|p| p.x).collect();
    let ys: Vec<f64> = pts.iter().map(|p| p.y).collect();
    let sg: Vec<f64> = pts.iter().map(|p| p.sigma).collect();
    let ones = vec![1.0; xs.len()];
    let mut best: Option<(f64, Vec<f64>)> = None;
    let mut consider = |chi2: f64, p: Vec<f64>| {
        if p.iter().all(|v| v.is_finite()) && best.as_ref().is_none_or(|(c, _)| chi2 < *c) {
            best = Some((chi2, p));
        }
    };
    match *law {
        Law::Eos => {
            for al in log_grid(0.2, 20.0, GRID_NODES) {
                let col: Vec<f64> = xs.iter().map(|x| -x.powf(2.0 / al)).collect();
                if let Some((c, chi2)) = linear_fit_weighted(&[ones.clone(), col], &ys, &sg) {
                    consider(chi2, vec![c[0], c[1], al]);
                }
            }
        }
        Law::MuI => {
            let xmin = xs.iter().copied().fold(f64::INFINITY, f64::min);
            let xmax = xs.iter().copied().fold(0.0, f64::max);
            for i0 in log_grid(1e-2 * xmin, 1e2 * xmax, GRID_NODES) {
                let col: Vec<f64> = xs.iter().map(|x| x / (x + i0)).collect();
                if let Some((c, chi2)) = linear_fit_weighted(&[ones.clone(), col], &ys, &sg) {
                    consider(chi2, vec![c[0], c[0] + c[1], i0]);
                }
            }
        }
        Law::MuPower { mu_s_fixed: None } => {
            for be in log_grid(0.05, 5.0, GRID_NODES) {
                let col: Vec<f64> = xs.iter().map(|x| x.powf(be)).collect();
                if let Some((c, chi2)) = linear_fit_weighted(&[ones.clone(), col], &ys, &sg) {
                    consider(chi2, vec![c[0], c[1], be]);
                }
            }
        }
        Law::MuPower {
            mu_s_fixed: Some(m),
        } => {
            let yr: Vec<f64> = ys.iter().map(|y| y - m).collect();
            for be in log_grid(0.05, 5.0, GRID_NODES) {
                let col: Vec<f64> = xs.iter().map(|x| x.powf(be)).collect();
                if let Some((c, chi2)) = linear_fit_weighted(&[col], &yr, &sg) {
                    consider(chi2, vec![c[0], be]);
                }
            }
        }
    }
    best.map(|(_, p)| p)
}

/// The least-squares problem handed to the LM crate: weighted residuals `(f - y)/sigma`.
struct Problem<'a> {
    law: Law,
    pts: &'a [Point],
    p: DVector<f64>,
}

impl Problem<'_> {
    fn weighted_jacobian(&self) -> DMatrix<f64> {
        let np = self.p.len();
        let mut grad = vec![0.0; np];
        let mut j = DMatrix::zeros(self.pts.len(), np);
        for (i, pt) in self.pts.iter().enumerate() {
            self.law.value_grad(self.p.as_slice(), pt.x, &mut grad);
            for k in 0..np {
                j[(i, k)] = grad[k] / pt.sigma;
            }
        }
        j
    }
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, x: &DVector<f64>) {
        self.p.copy_from(x);
    }

    fn params(&self) -> DVector<f64> {
        self.p.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        let p = self.p.as_slice();
        Some(DVector::from_iterator(
            self.pts.len(),
            self.pts
                .iter()
                .map(|pt| (self.law.eval(p, pt.x) - pt.y) / pt.sigma),
        ))
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        Some(self.weighted_jacobian())
    }
}

/// Invert the symmetric positive (semi)definite matrix `a`, after equilibration by its
/// diagonal. Returns `None` if it is singular to working precision.
fn invert_spd(a: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let mut d = DVector::zeros(n);
    for k in 0..n {
        let v = a[(k, k)];
        if !(v.is_finite() && v > 0.0) {
            return None;
        }
        d[k] = 1.0 / v.sqrt();
    }
    let s = DMatrix::from_fn(n, n, |i, j| a[(i, j)] * d[i] * d[j]);
    let eig = s.clone().symmetric_eigen();
    let emax = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
    let emin = eig
        .eigenvalues
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min);
    if emin.is_nan() || emax.is_nan() || emin <= 1e-13 * emax {
        return None;
    }
    let sinv = s.cholesky()?.inverse();
    Some(DMatrix::from_fn(n, n, |i, j| sinv[(i, j)] * d[i] * d[j]))
}

/// Fit `law` to `points` by weighted nonlinear least squares.
///
/// Starting values come from a deterministic grid scan (see the module docs), then all
/// parameters are refined with Levenberg–Marquardt using an analytic Jacobian.
/// Errors are `sqrt(diag((J^T W J)^(-1)) * chi^2_red)` — the covariance is scaled by the
/// reduced chi-square, so only the relative `sigma`s matter. If `chi^2` is exactly zero
/// the errors are zero.
///
/// Fails with [`FitError::BadPoint`] for invalid points, [`FitError::TooFewPoints`] if
/// `n < p + 1`, [`FitError::NoConvergence`] if the LM termination is not a success, and
/// [`FitError::Singular`] if `J^T W J` at the solution is singular.
pub fn fit(law: &Law, points: &[Point]) -> Result<FitResult, FitError> {
    for (index, pt) in points.iter().enumerate() {
        let reason = if !pt.x.is_finite() {
            Some("x is not finite")
        } else if pt.x <= 0.0 {
            Some("x must be > 0")
        } else if !pt.y.is_finite() {
            Some("y is not finite")
        } else if !pt.sigma.is_finite() {
            Some("sigma is not finite")
        } else if pt.sigma <= 0.0 {
            Some("sigma must be > 0")
        } else {
            None
        };
        if let Some(reason) = reason {
            return Err(FitError::BadPoint { index, reason });
        }
    }
    let fixed_ok = match law {
        Law::MuPower {
            mu_s_fixed: Some(m),
        } => m.is_finite(),
        _ => true,
    };
    if !fixed_ok {
        return Err(FitError::NoConvergence("fixed mu_s is not finite".into()));
    }
    let np = law.n_params();
    let n = points.len();
    if n < np + 1 {
        return Err(FitError::TooFewPoints {
            need: np + 1,
            got: n,
        });
    }

    let start = starting_values(law, points).ok_or(FitError::Singular)?;
    let problem = Problem {
        law: *law,
        pts: points,
        p: DVector::from_vec(start),
    };
    let lm = LevenbergMarquardt::new()
        .with_ftol(1e-13)
        .with_xtol(1e-13)
        .with_gtol(1e-13)
        .with_patience(200);
    let (problem, report) = lm.minimize(problem);
    if !report.termination.was_successful() {
        return Err(FitError::NoConvergence(format!("{:?}", report.termination)));
    }
    let params: Vec<f64> = problem.p.iter().copied().collect();
    let chi2 = problem
        .residuals()
        .map(|r| r.norm_squared())
        .unwrap_or(f64::NAN);
    if !chi2.is_finite() || params.iter().any(|v| !v.is_finite()) {
        return Err(FitError::NoConvergence(
            "non-finite parameters or chi^2".into(),
        ));
    }

    let j = problem.weighted_jacobian();
    let jtj = j.transpose() * &j;
    let inv = invert_spd(&jtj).ok_or(FitError::Singular)?;
    let dof = n - np;
    let reduced_chi2 = chi2 / dof as f64;
    let cov = inv * reduced_chi2;
    let covariance: Vec<Vec<f64>> = (0..np)
        .map(|i| (0..np).map(|k| cov[(i, k)]).collect())
        .collect();
    let errors = (0..np).map(|k| cov[(k, k)].max(0.0).sqrt()).collect();
    let fixed = match law {
        Law::MuPower {
            mu_s_fixed: Some(m),
        } => vec![("mu_s", *m)],
        _ => Vec::new(),
    };

    Ok(FitResult {
        law: law.name(),
        formula: law.formula(),
        names: law.param_names(),
        params,
        errors,
        covariance,
        fixed,
        chi2,
        dof,
        reduced_chi2,
        points: n,
        evaluations: report.number_of_evaluations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// SplitMix64 + Box–Muller standard normal generator (deterministic).
    struct Rng {
        s: u64,
        spare: Option<f64>,
    }

    impl Rng {
        fn new(seed: u64) -> Self {
            Rng {
                s: seed,
                spare: None,
            }
        }
        fn next_u64(&mut self) -> u64 {
            self.s = self.s.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.s;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }
        /// Uniform in (0, 1).
        fn uniform(&mut self) -> f64 {
            ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }
        fn normal(&mut self) -> f64 {
            if let Some(v) = self.spare.take() {
                return v;
            }
            let r = (-2.0 * self.uniform().ln()).sqrt();
            let t = 2.0 * std::f64::consts::PI * self.uniform();
            self.spare = Some(r * t.sin());
            r * t.cos()
        }
    }

    fn lin(lo: f64, hi: f64, n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
            .collect()
    }
    fn logs(lo: f64, hi: f64, n: usize) -> Vec<f64> {
        log_grid(lo, hi, n).collect()
    }

    struct Case {
        law: Law,
        truth: Vec<f64>,
        xs: Vec<f64>,
        sigma: f64,
    }

    fn cases() -> Vec<Case> {
        vec![
            Case {
                law: Law::Eos,
                truth: vec![0.84, 0.6, 1.5],
                xs: lin(0.02, 0.6, 25),
                sigma: 0.002,
            },
            Case {
                law: Law::MuI,
                truth: vec![0.3, 0.9, 0.3],
                xs: logs(0.01, 3.0, 30),
                sigma: 0.01,
            },
            Case {
                law: Law::MuPower { mu_s_fixed: None },
                truth: vec![0.0, 0.6, 0.6],
                xs: logs(0.01, 1.0, 25),
                sigma: 0.005,
            },
            Case {
                law: Law::MuPower {
                    mu_s_fixed: Some(0.0),
                },
                truth: vec![0.6, 0.6],
                xs: logs(0.01, 1.0, 25),
                sigma: 0.005,
            },
        ]
    }

    fn make_points(c: &Case, sigma: f64, rng: Option<&mut Rng>) -> Vec<Point> {
        let mut rng = rng;
        c.xs.iter()
            .map(|&x| {
                let noise = rng.as_mut().map_or(0.0, |r| r.normal() * sigma);
                Point {
                    x,
                    y: c.law.eval(&c.truth, x) + noise,
                    sigma,
                }
            })
            .collect()
    }

    #[test]
    fn recovers_parameters_within_three_sigma() {
        for (k, c) in cases().iter().enumerate() {
            let mut rng = Rng::new(1234 + k as u64);
            let pts = make_points(c, c.sigma, Some(&mut rng));
            let r = fit(&c.law, &pts).unwrap();
            assert_eq!(r.params.len(), c.truth.len());
            for i in 0..c.truth.len() {
                let dev = (r.params[i] - c.truth[i]).abs();
                assert!(
                    dev < 3.0 * r.errors[i],
                    "{} {}: got {} +- {}, truth {}",
                    r.law,
                    r.names[i],
                    r.params[i],
                    r.errors[i],
                    c.truth[i]
                );
            }
            assert_eq!(r.dof, pts.len() - c.truth.len());
            assert!(
                r.reduced_chi2 > 0.3 && r.reduced_chi2 < 2.5,
                "chi2_red {}",
                r.reduced_chi2
            );
            let x = c.xs[3];
            assert_eq!(r.eval(&c.law, x), c.law.eval(&r.params, x));
        }
    }

    #[test]
    fn exact_data_recovered() {
        for c in cases() {
            let pts = make_points(&c, 1e-3, None);
            let r = fit(&c.law, &pts).unwrap();
            for i in 0..c.truth.len() {
                let rel = (r.params[i] - c.truth[i]).abs() / c.truth[i].abs().max(1e-300);
                let ok = if c.truth[i] == 0.0 {
                    r.params[i].abs() < 1e-6
                } else {
                    rel < 1e-6
                };
                assert!(
                    ok,
                    "{} {}: {} vs {}",
                    r.law, r.names[i], r.params[i], c.truth[i]
                );
            }
            assert!(r.chi2 < 1e-10, "chi2 {}", r.chi2);
        }
    }

    fn median(v: &mut [f64]) -> f64 {
        v.sort_by(|a, b| a.partial_cmp(b).unwrap());
        let n = v.len();
        if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        }
    }

    #[test]
    fn monte_carlo_uncertainties() {
        let reps = 200;
        // All four laws.
        for (ci, c) in cases().iter().enumerate() {
            let np = c.truth.len();
            let mut rng = Rng::new(99 + ci as u64);
            let mut vals = vec![Vec::with_capacity(reps); np];
            let mut errs = vec![Vec::with_capacity(reps); np];
            for _ in 0..reps {
                let pts = make_points(c, c.sigma, Some(&mut rng));
                let r = fit(&c.law, &pts).unwrap();
                for k in 0..np {
                    vals[k].push(r.params[k]);
                    errs[k].push(r.errors[k]);
                }
            }
            for k in 0..np {
                let m = vals[k].iter().sum::<f64>() / reps as f64;
                let sd = (vals[k].iter().map(|v| (v - m).powi(2)).sum::<f64>() / (reps - 1) as f64)
                    .sqrt();
                let med = median(&mut errs[k]);
                let ratio = med / sd;
                println!(
                    "MC {} {}: empirical sd {sd:.4e}, median reported {med:.4e}, ratio {ratio:.3}",
                    c.law.name(),
                    c.law.param_names()[k]
                );
                assert!(
                    (ratio - 1.0).abs() < 0.25,
                    "{:?} param {k}: ratio {ratio}",
                    c.law
                );
            }
        }
    }

    #[test]
    fn doubling_sigma_leaves_params_and_errors() {
        for (k, c) in cases().iter().enumerate() {
            let mut rng = Rng::new(777 + k as u64);
            let pts = make_points(c, c.sigma, Some(&mut rng));
            let pts2: Vec<Point> = pts
                .iter()
                .map(|p| Point {
                    sigma: 2.0 * p.sigma,
                    ..*p
                })
                .collect();
            let a = fit(&c.law, &pts).unwrap();
            let b = fit(&c.law, &pts2).unwrap();
            for i in 0..c.truth.len() {
                let tol_p = 1e-6 * a.errors[i];
                assert!((a.params[i] - b.params[i]).abs() < tol_p, "param {i}");
                assert!(
                    (a.errors[i] - b.errors[i]).abs() < 1e-6 * a.errors[i],
                    "error {i}"
                );
            }
            assert!((b.chi2 * 4.0 - a.chi2).abs() < 1e-8 * a.chi2);
        }
    }

    #[test]
    fn error_cases() {
        let c = &cases()[0];
        let pts = make_points(c, c.sigma, None);
        assert_eq!(
            fit(&Law::Eos, &pts[..3]).unwrap_err(),
            FitError::TooFewPoints { need: 4, got: 3 }
        );
        assert_eq!(
            fit(
                &Law::MuPower {
                    mu_s_fixed: Some(0.0)
                },
                &pts[..2]
            )
            .unwrap_err(),
            FitError::TooFewPoints { need: 3, got: 2 }
        );
        let mut bad = pts.clone();
        bad[5].y = f64::NAN;
        assert!(matches!(
            fit(&Law::Eos, &bad),
            Err(FitError::BadPoint { index: 5, .. })
        ));
        let mut bad = pts.clone();
        bad[2].sigma = 0.0;
        assert!(matches!(
            fit(&Law::MuI, &bad),
            Err(FitError::BadPoint { index: 2, .. })
        ));
        let mut bad = pts.clone();
        bad[0].x = 0.0;
        assert!(matches!(
            fit(&Law::MuI, &bad),
            Err(FitError::BadPoint { index: 0, .. })
        ));
        // All x identical: the parameters are not determined.
        let same: Vec<Point> = (0..6)
            .map(|i| Point {
                x: 0.3,
                y: 0.5 + 0.01 * i as f64,
                sigma: 0.01,
            })
            .collect();
        assert_eq!(fit(&Law::Eos, &same).unwrap_err(), FitError::Singular);
        let e = FitError::TooFewPoints { need: 4, got: 3 };
        assert!(e.to_string().contains("need at least 4"));
    }

    #[test]
    fn robust_starting_values_other_regimes() {
        // Parameters away from the test defaults, with moderate noise.
        let other = [
            Case {
                law: Law::Eos,
                truth: vec![0.8, 0.3, 0.4],
                xs: lin(0.02, 0.6, 20),
                sigma: 0.003,
            },
            Case {
                law: Law::Eos,
                truth: vec![0.84, 0.5, 6.0],
                xs: lin(0.02, 0.6, 20),
                sigma: 0.001,
            },
            Case {
                law: Law::MuI,
                truth: vec![0.1, 0.5, 0.02],
                xs: logs(0.001, 1.0, 20),
                sigma: 0.01,
            },
            Case {
                law: Law::MuPower { mu_s_fixed: None },
                truth: vec![0.25, 1.2, 1.7],
                xs: logs(0.01, 1.0, 20),
                sigma: 0.01,
            },
        ];
        for (k, c) in other.iter().enumerate() {
            let mut rng = Rng::new(4321 + k as u64);
            let pts = make_points(c, c.sigma, Some(&mut rng));
            let r = fit(&c.law, &pts).unwrap();
            for i in 0..c.truth.len() {
                assert!(
                    (r.params[i] - c.truth[i]).abs() < 4.0 * r.errors[i],
                    "case {k} param {i}: {:?}",
                    r.params
                );
            }
        }
    }

    #[test]
    fn deterministic() {
        let c = &cases()[1];
        let mut rng = Rng::new(5);
        let pts = make_points(c, c.sigma, Some(&mut rng));
        assert_eq!(fit(&c.law, &pts).unwrap(), fit(&c.law, &pts).unwrap());
    }

    #[test]
    fn linear_fit_exact() {
        let xs = lin(0.0, 1.0, 7);
        let y: Vec<f64> = xs.iter().map(|x| 2.0 - 3.0 * x).collect();
        let (c, chi2) = linear_fit_weighted(&[vec![1.0; 7], xs.clone()], &y, &[0.1; 7]).unwrap();
        assert!((c[0] - 2.0).abs() < 1e-12 && (c[1] + 3.0).abs() < 1e-12 && chi2 < 1e-20);
        assert!(linear_fit_weighted(&[vec![1.0; 7], vec![2.0; 7]], &y, &[0.1; 7]).is_none());
    }
}
