//! Where the lens array really sits against the panel.

/// Where the lens array really sits against the panel (real hardware is never aligned exactly).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Calibration {
    /// Shift of the whole array, metres (x, y).
    pub shift: (f64, f64),
    /// Rotation of the array about its centre, radians (counter-clockwise).
    pub rotation: f64,
    /// Per-lens offsets of the lens centres, metres, index `b Mx + a` (lens column a, row b from the
    /// bottom); empty for none.
    pub lens_offsets: Vec<(f64, f64)>,
}
