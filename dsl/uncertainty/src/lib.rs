//! Uncertainty models of the face coefficients `delta` (SPEC.md section 1).
//!
//! - [`Gaussian`]: one `N(mu, Sigma)`, singular `Sigma` allowed; [`factor_psd`] gives the `L`
//!   with `Sigma = L L^T` that Lemma 1's cone constraint `mu^T q + Gamma ||L^T q|| <= 0` needs.
//! - [`Gmm`]: a mixture of [`Mode`]s; [`Gmm::pooled`] is the moment-matched single Gaussian
//!   (unimodal modelling).
//! - [`LabelledSamples`] -> [`EstimatedGmm`] of [`EstimatedMode`]s: moments from mode-labelled
//!   samples (Assumption 2), each keeping its sample count for Theorem 1.
//! - [`fit_gmm_em`]: splits unlabelled samples into modes (beyond the paper).
#![deny(missing_docs)]

#[cfg(feature = "em")]
pub mod em;
pub mod error;
pub mod factor;
pub mod gaussian;
pub mod gmm;
pub mod moments;

#[cfg(feature = "em")]
pub use em::{fit_gmm_em, fit_gmm_em_report, EmOptions, EmReport};
pub use error::UncertaintyError;
pub use factor::{factor_psd, symmetric_eigen, PSD_TOLERANCE, SYMMETRY_TOLERANCE};
pub use gaussian::Gaussian;
pub use gmm::{Gmm, Mode, WEIGHT_SUM_TOLERANCE};
pub use moments::{EstimatedGmm, EstimatedMode, LabelledSamples, MomentAccumulator};
