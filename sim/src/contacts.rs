//! Foot contact with the ground, as every engine reports it.

/// The ground's force on one foot (N, world frame) and where it acts (m, world frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FootContact {
    /// Where the force acts, m, world frame.
    pub point: [f64; 3],
    /// The force, N, world frame.
    pub force: [f64; 3],
}
