//! Small dense linear-algebra checks shared by the modeling statements.

use crate::error::ModelError;
use nalgebra::DMatrix;

/// Relative tolerance below which a negative eigenvalue counts as round-off.
pub(crate) const PSD_RELATIVE_TOL: f64 = 1e-9;

/// Check that `p` is finite, symmetric and positive semidefinite up to round-off.
pub(crate) fn check_psd(p: &DMatrix<f64>, what: &str) -> Result<(), ModelError> {
    if p.iter().any(|v| !v.is_finite()) {
        return Err(ModelError::NonFinite { what: what.into() });
    }
    let scale = p
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    let asym = (p - p.transpose()).abs().max();
    if asym > 1e-9 * scale {
        return Err(ModelError::NotSymmetric {
            what: what.into(),
            asymmetry: asym,
        });
    }
    let sym = (p + p.transpose()) * 0.5;
    let min_eig = sym.symmetric_eigenvalues().min();
    if min_eig < -PSD_RELATIVE_TOL * scale {
        return Err(ModelError::NotPsd {
            what: what.into(),
            min_eigenvalue: min_eig,
        });
    }
    Ok(())
}
