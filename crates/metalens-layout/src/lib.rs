//! The fabrication hand-off of a metalens array: the pillar layout that `metaii fig2 --lens library`
//! simulates, cell for cell, written as GDSII.
//!
//! - [`layout`]: every lens's lattice cells and their pillar levels ([`layout::Layout`]), the checks a mask
//!   shop asks for (minimum gap between neighbouring pillars, within lenses and across the seams between them;
//!   minimum feature), and the writers: hierarchical (one cell per pillar, one per distinct lens with each
//!   row's runs of equal pillars as array references, the array placing the lenses) or flat (every pillar its
//!   own polygon, streamed in bounded memory);
//! - [`gdsii`]: the streaming GDSII record writer.
//!
//! ```
//! use metalens_layout::layout::{Layout, Pillar, Spec};
//! use metalens_sim::design::{ArrayDesign, LensDesign, PhaseModel, Variation};
//! // A 2 x 2 array of small 8-level lenses (10 um, f = 50 um at 547 nm) on a 416 nm lattice.
//! let lens = LensDesign { width: 10e-6, focal_length: 50e-6, model: PhaseModel::Quantized { levels: 8 }, ..LensDesign::paper() };
//! let array = ArrayDesign { lens, pitch: 10e-6, count: (2, 2) };
//! let widths = vec![0.0, 100e-9, 150e-9, 190e-9, 230e-9, 270e-9, 310e-9, 350e-9];
//! let spec = Spec { lenses: array.lenses(&Variation::none()).unwrap(), widths, widths_y: None, pillar: Pillar::Square, layer: 1, datatype: 0, db_unit: 1e-9 };
//! let layout = Layout::new(spec, 1 << 30).unwrap();
//! let stats = layout.stats(30e-9);
//! let gds = layout.write_hierarchical(Vec::new()).unwrap();
//! assert!(stats.pillars > 0 && gds.len() > 100);
//! ```
//!
//! Conventions (cell centres, levels, the empty cell) are in docs/fab.md.

pub mod error;
pub mod gdsii;
pub mod layout;

pub use error::{Error, Result};
