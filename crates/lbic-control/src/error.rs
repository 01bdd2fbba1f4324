//! Errors of the linear-model, lifted-model and plant code.

use thiserror::Error;

/// Why a transfer function, a lifted model, a plant configuration or a
/// linear-algebra call was rejected.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ControlError {
    /// The numerator has no coefficient.
    #[error("transfer function numerator `num` is empty (needs at least b0)")]
    EmptyNumerator,
    /// The denominator has no coefficient.
    #[error("transfer function denominator `den` is empty (needs at least den[0] = 1)")]
    EmptyDenominator,
    /// The leading denominator coefficient is not exactly 1.
    #[error("transfer function den[0] = {value}, must be exactly 1 (den = [1, a1, a2, ...])")]
    DenominatorNotMonic {
        /// The offending leading coefficient.
        value: f64,
    },
    /// A coefficient is NaN or infinite.
    #[error("transfer function coefficient {field}[{index}] = {value} is not finite")]
    NonFiniteCoefficient {
        /// `"num"` or `"den"`.
        field: &'static str,
        /// Index inside the field.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// A lifted horizon longer than [`crate::lifted::MAX_HORIZON`] (its `q x q` matrices
    /// would not fit in a sane amount of memory).
    #[error(
        "lifted horizon q = {q} samples is longer than the bound of {max} samples ({max_s} s at 100 Hz): its q x q matrices would need {mb} MB each"
    )]
    HorizonTooLong {
        /// The requested horizon, samples.
        q: usize,
        /// The bound, samples.
        max: usize,
        /// The bound, s at 100 Hz.
        max_s: f64,
        /// Memory of one `q x q` matrix at the requested horizon, MB.
        mb: u64,
    },
    /// A parameter is outside its allowed range.
    #[error("parameter `{field}` = {value} is invalid: {reason}")]
    InvalidParameter {
        /// Name of the parameter (with its DoF index where it has one).
        field: String,
        /// The offending value.
        value: f64,
        /// The bound or rule it breaks.
        reason: &'static str,
    },
    /// Two sequences that must have the same length do not.
    #[error("length mismatch: `{what}` has {got} entries, expected {expected}")]
    LengthMismatch {
        /// What was being compared.
        what: &'static str,
        /// Length found.
        got: usize,
        /// Length expected.
        expected: usize,
    },
    /// A dense linear-algebra routine failed (did not converge, or bad shape).
    #[error("linear algebra failure in {op}: {detail}")]
    Linalg {
        /// The routine (for example `eigenvalues`).
        op: &'static str,
        /// What went wrong.
        detail: String,
    },
}
