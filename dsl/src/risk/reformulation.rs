//! The deterministic second-order cone form of one mode's risk constraint (Lemma 1 and
//! Theorem 1, SPEC.md sections 1-2):
//!
//! ```text
//! mu^T q + c ||L^T q||_2 (+ c_nd ||q||_2) <= rhs,     Sigma = L L^T
//! ```
//!
//! with `c = Gamma` (trusted moments), `c = r1 + Gamma sqrt(1 + r2)` (robust, one-dimensional
//! mean bound), or `c = Gamma sqrt(1 + r2)` and
//! `c_nd = sqrt(T2_{n,N-1}(1-beta_mean)/N) sqrt(lambda_max(Sigma))` (robust, n-dimensional).

use crate::error::ModelError;
use crate::risk::constants::{mean_bound_nd, r2, robust_coefficients, RiskKind};
use crate::risk::statement::{MeanBound, Moments};
use crate::uncertainty::{factor_psd, Gaussian};
use nalgebra::{DMatrix, DVector};

/// The data of one mode's cone constraint.
#[derive(Clone, Debug, PartialEq)]
pub struct ModeCone {
    /// The mean `mu`.
    pub mu: DVector<f64>,
    /// `c L`, so that the norm term is `||(c L)^T q||`.
    pub scaled_factor: DMatrix<f64>,
    /// The coefficient `c` of `||L^T q||`.
    pub coefficient: f64,
    /// `Gamma` of the kind and eps.
    pub gamma: f64,
    /// The n-dimensional mean-bound coefficient `c_nd` of `||q||`, when used.
    pub nd: Option<f64>,
}

impl ModeCone {
    /// Compute the cone data of one mode.
    pub fn new(
        what: &str,
        gaussian: &Gaussian,
        n_samples: Option<usize>,
        kind: RiskKind,
        eps: f64,
        moments: &Moments,
    ) -> Result<ModeCone, ModelError> {
        let err = |e: &dyn std::fmt::Display| ModelError::InvalidRisk {
            what: what.into(),
            why: e.to_string(),
        };
        let gamma = kind.gamma(eps).map_err(|e| err(&e))?;
        let l = factor_psd(gaussian.cov()).map_err(|e| err(&e))?;
        let (coefficient, nd) = match moments {
            Moments::Trusted => (gamma, None),
            Moments::Robust { beta, mean_bound } => {
                let n = n_samples.ok_or_else(|| ModelError::InvalidRisk {
                    what: what.into(),
                    why: "robust moments need a sample count".into(),
                })?;
                match mean_bound {
                    MeanBound::OneDim => {
                        let c = robust_coefficients(kind, eps, n, *beta).map_err(|e| err(&e))?;
                        (c.coefficient, None)
                    }
                    MeanBound::NDim => {
                        let r2 = r2(n, beta.beta_cov()).map_err(|e| err(&e))?;
                        let cn = mean_bound_nd(n, gaussian.dim(), beta.beta_mean())
                            .map_err(|e| err(&e))?;
                        // sqrt(lambda_max(L L^T)) is the largest singular value of L.
                        let sigma_max = l
                            .clone()
                            .svd(false, false)
                            .singular_values
                            .iter()
                            .fold(0.0f64, |m, s| m.max(*s));
                        (gamma * (1.0 + r2).sqrt(), Some(cn * sigma_max))
                    }
                }
            }
        };
        Ok(ModeCone {
            mu: gaussian.mean().clone(),
            scaled_factor: l * coefficient,
            coefficient,
            gamma,
            nd,
        })
    }

    /// `mu^T q + ||(cL)^T q|| + c_nd ||q||` at a numeric `q`.
    pub fn value(&self, q: &DVector<f64>) -> f64 {
        let mut v = self.mu.dot(q) + (self.scaled_factor.transpose() * q).norm();
        if let Some(c) = self.nd {
            v += c * q.norm();
        }
        v
    }
}
