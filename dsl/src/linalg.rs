//! Small dense linear-algebra checks shared by the modeling statements.

use crate::error::ModelError;
use crate::uncertainty::{factor_psd, UncertaintyError};
use nalgebra::DMatrix;

/// Check that `p` is finite, symmetric and positive semidefinite up to round-off, with the
/// crate's one eigen-decomposition ([`factor_psd`]) and its tolerances.
pub(crate) fn check_psd(p: &DMatrix<f64>, what: &str) -> Result<(), ModelError> {
    match factor_psd(p) {
        Ok(_) => Ok(()),
        Err(UncertaintyError::NotPsd { min_eigenvalue, .. }) => Err(ModelError::NotPsd {
            what: what.into(),
            min_eigenvalue,
        }),
        Err(UncertaintyError::NotSymmetric { upper, lower, .. }) => Err(ModelError::NotSymmetric {
            what: what.into(),
            asymmetry: (upper - lower).abs(),
        }),
        Err(UncertaintyError::NotSquare { rows, cols }) => Err(ModelError::DimensionMismatch {
            what: what.into(),
            expected: rows,
            found: cols,
        }),
        Err(_) => Err(ModelError::NonFinite { what: what.into() }),
    }
}
