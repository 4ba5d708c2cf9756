//! Risk statements and the constants of their deterministic forms.
//!
//! [`constants`] holds the scalar coefficients of Lemma 1 (`Gamma`) and Theorem 1 (`r1`, `r2`)
//! of the paper, and the mean-bound constants `C1`, `C2` of its Remark.

pub mod constants;
pub mod reformulation;
pub mod statement;

pub use constants::{
    c1, c2, gamma_chance, gamma_cvar, mean_bound_nd, r1, r2, robust_coefficients, robust_gamma,
    ConstantsError, MomentBeta, RiskKind, RobustCoefficients, PAPER_BETA,
};
pub use reformulation::ModeCone;
pub use statement::{
    AvoidEvent, BigM, Delta, FaceDelta, JointAllocation, MeanBound, ModeAllocation, Moments,
    PolytopeMode, RiskSpec, RiskStatement, UncertainPolytope,
};
