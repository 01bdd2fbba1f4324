//! The feedforward seam: a reference trajectory in, feedforward inputs out.
//!
//! Implemented by the CNN policy (`lbic-policy`), a recorded ILC result, the
//! inverse of the nominal linear model, and zero. The online loop calls it at
//! 10 Hz over the current reference; the 100 Hz controller adds PID feedback.

use crate::NUM_DOFS;

/// Why a feedforward could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FeedforwardError {
    /// The reference is empty or contains a non-finite value.
    #[error("invalid reference: {0}")]
    InvalidReference(String),
    /// The implementation failed (for example a network evaluation error).
    #[error("feedforward failed: {0}")]
    Failed(String),
}

/// Computes feedforward inputs for a whole reference.
pub trait Feedforward {
    /// Feedforward pressure differences (pressure units, one row per 10 ms sample, DoF0..3)
    /// for the reference `q_rel_rad`: joint positions of DoF0-2 relative to rest, rad, at
    /// 100 Hz. The output has the same length as the input.
    fn feedforward(
        &mut self,
        q_rel_rad: &[[f64; 3]],
    ) -> Result<Vec<[f64; NUM_DOFS]>, FeedforwardError>;

    /// A short human-readable name (for reports).
    fn name(&self) -> String;
}

/// The zero feedforward: feedback only.
#[derive(Debug, Clone, Copy, Default)]
pub struct ZeroFeedforward;

impl Feedforward for ZeroFeedforward {
    fn feedforward(
        &mut self,
        q_rel_rad: &[[f64; 3]],
    ) -> Result<Vec<[f64; NUM_DOFS]>, FeedforwardError> {
        Ok(vec![[0.0; NUM_DOFS]; q_rel_rad.len()])
    }

    fn name(&self) -> String {
        "zero".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_has_the_reference_length() {
        let u = ZeroFeedforward.feedforward(&[[0.1, 0.2, 0.3]; 7]).unwrap();
        assert_eq!(u.len(), 7);
        assert!(u.iter().flatten().all(|&v| v == 0.0));
    }
}
