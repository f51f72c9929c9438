//! The metaii library API: every experiment of the toolkit as a typed function, `Request -> Report`.
//!
//! The `metaii` program, the Python package, the sweep engine and the live viewer all call this crate. Each
//! experiment module has a request (what to compute, SI units, `Default` = the command's defaults), a `run`
//! function taking the request and a [`Context`] (parallelism and progress, never a process-wide setting), and
//! a report that carries its arrays. Reports derive `Serialize`/`Deserialize`; their JSON is what
//! `metaii ... --json` prints (arrays are skipped there but kept in the report). Writing files is a separate
//! step, `report.write(dir)`, so a caller gets data without touching the disk.
//!
//! - [`system`]: the first-order model of a display system; [`fig2`]: the metalens array end to end (the
//!   paper's Fig. 2); [`propagate`]: one lens to a distance by the planner's method;
//! - [`rcwa`]: one nanopillar cell; [`library`]: the pillar library and its discrete set;
//! - [`render`]: elemental image arrays (and sequences); [`view`]: the retinal image; [`focus_cue`]: the
//!   paper's focus-cue and parallax experiment; [`resolution`]: the ring target, through-focus modulation and
//!   the eyebox;
//! - [`live`]: the state a live viewer's controls set and the prepared eyes, tables and kernels behind it, in a
//!   bounded cache (`metaii serve`);
//! - [`design`]: the paper's next designs by optimisation (the field-corrected edge lens, RGB-aware pillars);
//!   [`bifocal`]: the polarisation-multiplexed bifocal array for an extended depth of field;
//! - [`study`] and [`bench`]: accuracy against time, and timings; [`demo`]: all of it on the paper's systems;
//! - [`input`]: systems and scenes by file or built-in name (compiled in), quantities; [`output`]: atomic
//!   writes; [`timing`]: medians and the CPU model; [`memory`] and [`work`]: memory and run-time estimates, refused
//!   before allocating or starting.
//!
//! ```
//! use metaii_api::{Context, system};
//! let report = system::run(&system::Request::default(), &Context::new()).unwrap();
//! assert!((report.cdp_z_m.unwrap() + 36.25e-3).abs() < 1e-6); // the paper's real mode: 36.25 mm behind
//! ```
//!
//! Errors are one [`Error`]: [`Error::Input`] when the request, a system or a scene file is at fault (the CLI
//! exits with code 2), [`Error::Failed`] when the work failed. Conventions are in docs/conventions.md, the
//! command-line contract in docs/cli.md, this crate's shape in docs/api.md.

pub mod context;
pub mod error;
#[doc(hidden)]
pub mod fuzz;
pub mod input;
pub mod material;
pub mod memory;
pub mod output;
pub mod timing;
pub mod work;

pub mod bench;
pub mod bifocal;
pub mod birefringent;
pub mod demo;
pub mod design;
pub mod fig2;
pub mod focus_cue;
pub mod gds;
pub mod library;
pub mod live;
pub mod propagate;
pub mod rcwa;
pub mod render;
pub mod resolution;
pub mod study;
pub mod system;
pub mod view;

pub use context::{Context, Progress, Silent};
pub use error::{Error, Result, bad_input, failed};
