//! The live explorer behind `metaii serve`: the state a viewer's controls set ([`State`]), and the prepared
//! eyes, look-up tables and kernels behind it, held in a bounded least-recently-used cache ([`Explorer`]).
//!
//! A front end turns its controls into a [`State`] (from URL query pairs with [`State::from_pairs`]) and asks the
//! explorer for the system ([`Explorer::system`]), the elemental image array ([`Explorer::eia`]), the retinal
//! image ([`Explorer::view`], the fast method or the ray-sampled reference with its difference from the fast
//! one) or the focus-cue figures with a through-focus curve ([`Explorer::focus`]). Every result is cached by the
//! state it depends on and nothing else: moving the accommodation re-forms the image through a new eye but
//! reuses the table; changing the colour reuses the eye's prepared channels.
//!
//! ```
//! use metaii_api::live::{Explorer, State};
//! let ex = Explorer::new(None, None, 256 << 20).unwrap();
//! let state = State::from_pairs(&[("focus_mm", "-36.25"), ("retina", "96")]).unwrap();
//! let view = ex.view(&state, &|| false).unwrap();
//! assert_eq!(view.info.retina.samples, 96);
//! assert!(view.png.starts_with(b"\x89PNG"));
//! ```
//!
//! Scenes are built-in names, or files under the explorer's scene folder: a path that is absolute, has a `..`
//! or resolves outside the folder (through a link, or a layer image's path) is refused. Errors are the CLI's
//! one-line messages, named by the query key (`focus_mm: ...`).

use crate::error::{Error, Result, bad_input, failed};
use crate::input::{BUILTIN_SCENES, builtin_scene};
use crate::view::{Diagnostics, Kernel, Method, finite, pillar_psfs, quantized_psf};
use ii_render::scene::{Layer, Scene};
use ii_render::system::System;
use ii_view::eye::{Eye, Retina};
use ii_view::focus::{glyph_metrics, glyph_window, render_eia};
use ii_view::image::{PsfModel, RetinalImage, ViewOptions, Viewer};
use ndarray::Array3;
use serde::{Deserialize, Serialize};
use std::any::Any;
use std::collections::HashMap;
use std::path::{Component, Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::Instant;

/// The lens model of the beam kernels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Lens {
    /// The ideal lens design, wave optics ([`Kernel::Wave`]).
    #[default]
    Ideal,
    /// The phase quantised to `levels` levels per cell ([`Kernel::Quantized`]).
    Quantized,
    /// The pillar-realised lens of `levels` pillars, RCWA at each colour ([`Kernel::Pillars`]).
    Pillars,
}

/// Which colours are shown and simulated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Colour {
    /// Red (630 nm) only.
    Red,
    /// Green (547 nm) only.
    Green,
    /// Blue (460 nm) only.
    Blue,
    /// All three.
    #[default]
    White,
}

impl Colour {
    /// The channels (R, G, B) this colour keeps.
    pub fn channels(self) -> [bool; 3] {
        match self {
            Colour::Red => [true, false, false],
            Colour::Green => [false, true, false],
            Colour::Blue => [false, false, true],
            Colour::White => [true, true, true],
        }
    }
}

/// What the controls set, SI units. `Default` is the paper's real-mode view: the eye accommodated on the "3"
/// (-36.25 mm) on axis, the system's pupil, relief and gap, the ideal lens, white light, the scene's depths.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct State {
    /// A built-in system name (`paper-real`, `paper-ar`); `None` is the explorer's system.
    pub system: Option<String>,
    /// A built-in scene name or a file under the scene folder; `None` is the explorer's scene.
    pub scene: Option<String>,
    /// The plane the eye accommodates to (m, signed z); negative infinity is a relaxed eye.
    pub focus: f64,
    /// View angle about the array centre (rad).
    pub angle: f64,
    /// Pupil diameter override (m).
    pub pupil: Option<f64>,
    /// Eye relief override (m).
    pub relief: Option<f64>,
    /// Gap override (m).
    pub gap: Option<f64>,
    /// The lens model.
    pub lens: Lens,
    /// Phase or pillar levels of the quantised and pillar lenses.
    pub levels: usize,
    /// The colours shown.
    pub colour: Colour,
    /// Each layer's depth (m, in the scene's order, nearest first); empty keeps the scene's.
    pub depths: Vec<f64>,
    /// Show one layer alone (its name); `None` shows them all.
    pub solo: Option<String>,
    /// Retinal samples per side.
    pub retina: usize,
    /// Fast method or the ray-sampled reference.
    pub method: Method,
    /// Pupil rays per retinal sample of the reference.
    pub rays: usize,
}

impl Default for State {
    fn default() -> Self {
        State {
            system: None,
            scene: None,
            focus: -36.25e-3,
            angle: 0.0,
            pupil: None,
            relief: None,
            gap: None,
            lens: Lens::Ideal,
            levels: 8,
            colour: Colour::White,
            depths: Vec::new(),
            solo: None,
            retina: 512,
            method: Method::Fast,
            rays: 100,
        }
    }
}

/// The query keys [`State::from_pairs`] reads (`format`, `client` and `seq` are the server's and ignored here).
pub const KEYS: &[&str] = &[
    "system",
    "scene",
    "focus_mm",
    "angle_deg",
    "pupil_mm",
    "relief_mm",
    "gap_mm",
    "lens",
    "levels",
    "colour",
    "depth_mm",
    "solo",
    "retina",
    "method",
    "rays",
    "format",
    "client",
    "seq",
];

/// The largest retina a request may ask for (samples per side).
pub const MAX_RETINA: usize = 1024;

/// The most pupil rays per retinal sample of a reference request.
pub const MAX_RAYS: usize = 2000;

impl State {
    /// Parse query pairs. Lengths are in mm (`focus_mm` also takes `inf`), angles in degrees, lists
    /// comma-separated; an unknown key, a repeated key or a bad value is refused naming the key.
    pub fn from_pairs<K: AsRef<str>, V: AsRef<str>>(pairs: &[(K, V)]) -> Result<State> {
        let mut s = State::default();
        let mut seen: Vec<&str> = Vec::new();
        for (k, v) in pairs {
            let (k, v) = (k.as_ref(), v.as_ref().trim());
            let Some(&key) = KEYS.iter().find(|&&x| x == k) else {
                return Err(bad_input(format!("{k}: unknown parameter (expected one of {})", KEYS.join(", "))));
            };
            if seen.contains(&key) {
                return Err(bad_input(format!("{k}: given more than once")));
            }
            seen.push(key);
            let mm = |v: &str| -> Result<f64> {
                let x: f64 = v.parse().map_err(|_| bad_input(format!("{k}: expected a number of millimetres, got `{v}`")))?;
                if !x.is_finite() {
                    return Err(bad_input(format!("{k}: expected a finite number of millimetres, got `{v}`")));
                }
                Ok(x * 1e-3)
            };
            let count = |v: &str, lo: usize, hi: usize| -> Result<usize> {
                v.parse::<usize>()
                    .ok()
                    .filter(|n| (lo..=hi).contains(n))
                    .ok_or_else(|| bad_input(format!("{k}: expected a whole number from {lo} to {hi}, got `{v}`")))
            };
            match key {
                "system" => s.system = Some(v.to_string()),
                "scene" => s.scene = Some(v.to_string()),
                "focus_mm" => s.focus = if v == "inf" || v == "-inf" { f64::NEG_INFINITY } else { mm(v)? },
                "angle_deg" => {
                    let a: f64 = v.parse().map_err(|_| bad_input(format!("{k}: expected a number of degrees, got `{v}`")))?;
                    if !(a.is_finite() && a.abs() < 60.0) {
                        return Err(bad_input(format!("{k}: expected degrees within +-60, got `{v}`")));
                    }
                    s.angle = a.to_radians();
                }
                "pupil_mm" => s.pupil = Some(mm(v)?),
                "relief_mm" => s.relief = Some(mm(v)?),
                "gap_mm" => s.gap = Some(mm(v)?),
                "lens" => {
                    s.lens = match v {
                        "ideal" => Lens::Ideal,
                        "quantized" => Lens::Quantized,
                        "pillars" => Lens::Pillars,
                        _ => return Err(bad_input(format!("{k}: expected ideal, quantized or pillars, got `{v}`"))),
                    }
                }
                "levels" => s.levels = count(v, 2, 64)?,
                "colour" => {
                    s.colour = match v {
                        "red" => Colour::Red,
                        "green" => Colour::Green,
                        "blue" => Colour::Blue,
                        "white" => Colour::White,
                        _ => return Err(bad_input(format!("{k}: expected red, green, blue or white, got `{v}`"))),
                    }
                }
                "depth_mm" => s.depths = v.split(',').filter(|t| !t.trim().is_empty()).map(|t| mm(t.trim())).collect::<Result<_>>()?,
                "solo" => s.solo = (!v.is_empty()).then(|| v.to_string()),
                "retina" => s.retina = count(v, 16, MAX_RETINA)?,
                "method" => {
                    s.method = match v {
                        "fast" => Method::Fast,
                        "reference" => Method::Reference,
                        _ => return Err(bad_input(format!("{k}: expected fast or reference, got `{v}`"))),
                    }
                }
                "rays" => s.rays = count(v, 1, MAX_RAYS)?,
                _ => {} // format, client, seq: the server's
            }
        }
        Ok(s)
    }

    fn kernel(&self) -> Kernel {
        match self.lens {
            Lens::Ideal => Kernel::Wave,
            Lens::Quantized => Kernel::Quantized { levels: self.levels },
            Lens::Pillars => Kernel::Pillars { levels: self.levels },
        }
    }

    /// Cache keys: every part of the state a result depends on, and nothing else.
    fn system_key(&self) -> String {
        format!("{:?}|{:?}|{:?}|{:?}", self.system, self.pupil.map(f64::to_bits), self.relief.map(f64::to_bits), self.gap.map(f64::to_bits))
    }
    fn scene_key(&self) -> String {
        let depths: Vec<u64> = self.depths.iter().map(|d| d.to_bits()).collect();
        format!("{}|{:?}|{depths:?}", self.system_key(), self.scene)
    }
    fn kernel_key(&self) -> String {
        // The quantised and pillar kernels depend on the lens alone (its system's lens array and materials).
        match self.lens {
            Lens::Ideal => "wave".into(),
            _ => format!("{:?}|{:?}|{}", self.system, self.lens, self.levels),
        }
    }
    fn viewer_key(&self, retina: usize) -> String {
        format!("{}|{}|{}|{}|{retina}", self.system_key(), self.kernel_key(), self.focus.to_bits(), self.angle.to_bits())
    }
    fn eye_key(&self, retina: usize) -> String {
        format!("{}|{}|{}|{}|{retina}|{:?}", self.system_key(), self.kernel_key(), self.focus.to_bits(), self.angle.to_bits(), self.colour)
    }
}

/// One layer as the page lists it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LayerInfo {
    /// The layer's name (its image's file stem).
    pub name: String,
    /// Its depth.
    pub z_m: f64,
    /// Its voxels per side.
    pub voxels: [usize; 2],
}

/// What `/api/system` answers: the system's derived figures, the scene's layers and the choices offered.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SystemInfo {
    /// The system's first-order report (`metaii system --json`).
    pub system: crate::system::Report,
    /// The scene's source (`built-in:NAME` or its path under the scene folder).
    pub scene: String,
    /// Its layers, nearest first.
    pub layers: Vec<LayerInfo>,
    /// The scene's warnings against this system.
    pub scene_warnings: Vec<String>,
    /// The eye relief (m), which converts accommodation between dioptres and z.
    pub eye_relief_m: f64,
    /// The pupil diameter (m).
    pub pupil_diameter_m: f64,
    /// The gap (m).
    pub gap_m: f64,
    /// The retina's default angular field (rad).
    pub retina_field_rad: f64,
    /// Scenes that may be asked for: the built-in names and the files under the scene folder.
    pub scenes: Vec<String>,
    /// Built-in systems.
    pub systems: Vec<String>,
}

/// One glyph's place on the retina.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GlyphWindow {
    /// The layer's name.
    pub name: String,
    /// Its depth.
    pub z_m: f64,
    /// Its window on the retinal image: rows `[r0, r1)` and columns `[c0, c1)` (the ideal image's bounding box
    /// grown by 10 % of its larger side).
    pub window_px: [usize; 4],
    /// The normalised gradient energy of its ideal (pinhole-eye) image over that window, per sample squared: a
    /// page divides the same figure of its own pixels by this for the sharpness (central differences,
    /// `sum |grad I|^2 / sum I^2` over the window's interior, linear irradiance).
    pub ideal_gradient_energy_px: f64,
}

/// The retina's sampling.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RetinaInfo {
    /// Samples per side.
    pub samples: usize,
    /// Angular pitch (rad).
    pub pitch_rad: f64,
}

/// The figures of one retinal image (the JSON of `/api/view?format=json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ViewInfo {
    /// `fast` or `reference`.
    pub method: Method,
    /// The accommodated plane (`null` for a relaxed eye).
    pub focus_z_m: Option<f64>,
    /// The accommodation from the pupil (dioptres).
    pub vergence_per_m: f64,
    /// View angle.
    pub view_angle_rad: f64,
    /// Pupil diameter.
    pub pupil_diameter_m: f64,
    /// The retina.
    pub retina: RetinaInfo,
    /// Brightest sample (an in-focus white layer is 1).
    pub peak: f64,
    /// The kernel model of each simulated channel.
    pub models: Vec<String>,
    /// The fast method's diagnostics per channel (R, G, B; zero for a channel not simulated).
    pub diagnostics: Vec<Diagnostics>,
    /// Every warning of the system, the scene, the eye and the method.
    pub warnings: Vec<String>,
    /// Each layer's window on the retina.
    pub glyphs: Vec<GlyphWindow>,
    /// Whether the prepared eye (mapping and kernels) came from the cache.
    pub eye_cached: bool,
    /// Seconds to prepare the eye (0 when cached).
    pub prepare_s: f64,
    /// Seconds of the image formation.
    pub image_s: f64,
    /// For the reference: the relative L2 difference of the fast image's luminance from it.
    pub rel_l2_fast_vs_reference: Option<f64>,
    /// For the reference: its pupil rays per sample.
    pub rays: Option<usize>,
}

/// A retinal image: its figures, its irradiance and its display PNG.
#[derive(Clone, Debug)]
pub struct View {
    /// The figures.
    pub info: ViewInfo,
    /// The linear irradiance `(3, n, n)`, row 0 at the top.
    pub image: Array3<f64>,
    /// 8-bit sRGB PNG of the irradiance (1 = white; clipped above).
    pub png: Vec<u8>,
}

/// An elemental image array.
#[derive(Clone, Debug)]
pub struct Eia {
    /// Panel pixels `(rows, cols)`.
    pub dims: (usize, usize),
    /// RGB bytes, row-major from the top.
    pub rgb: Vec<u8>,
    /// 8-bit RGB PNG of it.
    pub png: Vec<u8>,
    /// Seconds to build its table and render it.
    pub render_s: f64,
}

/// One glyph's sharpness at the current accommodation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GlyphSharpness {
    /// The layer's name.
    pub name: String,
    /// Its depth.
    pub z_m: f64,
    /// Its accommodation from the pupil (dioptres).
    pub vergence_per_m: f64,
    /// Normalised gradient energy against its ideal image (the focus-cue sharpness of `metaii focus-cue`).
    pub sharpness: f64,
}

/// Sharpness through focus, per glyph.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Curve {
    /// The accommodations sampled (dioptres from the pupil), ascending.
    pub vergence_per_m: Vec<f64>,
    /// The same as planes (m).
    pub z_m: Vec<f64>,
    /// Per glyph (nearest first), its sharpness at each accommodation.
    pub sharpness: Vec<Vec<f64>>,
}

/// The focus-cue figures (the JSON of `/api/focus-cue`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Focus {
    /// The accommodated plane (`null` for a relaxed eye).
    pub focus_z_m: Option<f64>,
    /// Its vergence (dioptres).
    pub vergence_per_m: f64,
    /// Per glyph at the current accommodation.
    pub glyphs: Vec<GlyphSharpness>,
    /// The sharper glyph's name.
    pub sharper: String,
    /// The focus-cue ratio: the sharper glyph's sharpness over the other's (two glyphs; `null` otherwise).
    pub ratio: Option<f64>,
    /// The through-focus curve.
    pub curve: Curve,
    /// How the figures are computed.
    pub definition: String,
    /// Seconds of this answer (the curve's included when it was not cached).
    pub seconds: f64,
    /// Whether the curve came from the cache.
    pub curve_cached: bool,
}

/// The cache's state (`/api/stats`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CacheStats {
    /// Entries held.
    pub entries: usize,
    /// Bytes they hold by estimate.
    pub bytes: u64,
    /// The limit.
    pub limit_bytes: u64,
    /// Answers from the cache.
    pub hits: u64,
    /// Answers computed.
    pub misses: u64,
    /// Entries evicted.
    pub evictions: u64,
}

type Shared = Arc<dyn Any + Send + Sync>;
type Slot = Arc<OnceLock<std::result::Result<(Shared, u64), (bool, String)>>>;

struct Lru {
    entries: HashMap<String, (Shared, u64, u64)>,
    inflight: HashMap<String, Slot>,
    bytes: u64,
    tick: u64,
    hits: u64,
    misses: u64,
    evictions: u64,
}

/// A cache bounded in bytes, least recently used out first. Concurrent requests for one key compute it once
/// (the later ones wait for the first); errors are not kept.
struct Cache {
    limit: u64,
    lru: Mutex<Lru>,
}

impl Cache {
    fn new(limit: u64) -> Self {
        let lru = Lru { entries: HashMap::new(), inflight: HashMap::new(), bytes: 0, tick: 0, hits: 0, misses: 0, evictions: 0 };
        Cache { limit, lru: Mutex::new(lru) }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Lru> {
        // A panic while the lock was held leaves consistent data (every update is one statement).
        self.lru.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The value under `key`, or `compute`'s (value and its bytes), kept. Returns whether it was held. A
    /// request that waited for another's computation of the key, which that request's own cancellation
    /// stopped ([`SUPERSEDED`]), computes it itself.
    fn get<T: Send + Sync + 'static>(&self, key: String, compute: impl FnOnce() -> Result<(T, u64)>) -> Result<(Arc<T>, bool)> {
        let mut compute = Some(compute);
        loop {
            let slot = {
                let mut g = self.lock();
                g.tick += 1;
                let tick = g.tick;
                if let Some(e) = g.entries.get_mut(&key) {
                    e.2 = tick;
                    let v = e.0.clone();
                    g.hits += 1;
                    return v.downcast::<T>().map(|v| (v, true)).map_err(|_| failed(format!("cache: {key} holds another type")));
                }
                g.misses += 1;
                g.inflight.entry(key.clone()).or_default().clone()
            };
            let out = slot.get_or_init(|| {
                let f = compute.take().expect("a slot is initialised once, by the caller that made it run");
                f().map(|(v, b)| (Arc::new(v) as Shared, b)).map_err(|e| (e.is_input(), e.to_string()))
            });
            let mut g = self.lock();
            if g.inflight.get(&key).is_some_and(|s| Arc::ptr_eq(s, &slot)) {
                g.inflight.remove(&key);
                if let Ok((v, b)) = out
                    && *b <= self.limit
                {
                    g.tick += 1;
                    let tick = g.tick;
                    g.bytes += b;
                    if let Some(old) = g.entries.insert(key.clone(), (v.clone(), *b, tick)) {
                        g.bytes -= old.1;
                    }
                    while g.bytes > self.limit {
                        let Some(oldest) = g.entries.iter().min_by_key(|(_, e)| e.2).map(|(k, _)| k.clone()) else { break };
                        if let Some(e) = g.entries.remove(&oldest) {
                            g.bytes -= e.1;
                            g.evictions += 1;
                        }
                    }
                }
            }
            drop(g);
            return match out {
                Ok((v, _)) => v.clone().downcast::<T>().map(|v| (v, false)).map_err(|_| failed(format!("cache: {key} holds another type"))),
                Err((false, m)) if m == SUPERSEDED && compute.is_some() => continue,
                Err((true, m)) => Err(Error::Input(m.clone())),
                Err((false, m)) => Err(Error::Failed(m.clone())),
            };
        }
    }

    /// Count the entry under `key` (if held) at `bytes` now, evicting others to stay within the limit.
    fn resize(&self, key: &str, bytes: u64) {
        let mut g = self.lock();
        let Some(e) = g.entries.get_mut(key) else { return };
        let old = std::mem::replace(&mut e.1, bytes);
        g.bytes = g.bytes - old + bytes;
        while g.bytes > self.limit {
            // The entry itself goes last: it is in use.
            let Some(oldest) = g.entries.iter().filter(|(k, _)| *k != key).min_by_key(|(_, e)| e.2).map(|(k, _)| k.clone()) else {
                break;
            };
            if let Some(e) = g.entries.remove(&oldest) {
                g.bytes -= e.1;
                g.evictions += 1;
            }
        }
        if g.bytes > self.limit
            && let Some(e) = g.entries.remove(key)
        {
            g.bytes -= e.1;
            g.evictions += 1;
        }
    }

    fn stats(&self) -> CacheStats {
        let g = self.lock();
        CacheStats {
            entries: g.entries.len(),
            bytes: g.bytes,
            limit_bytes: self.limit,
            hits: g.hits,
            misses: g.misses,
            evictions: g.evictions,
        }
    }
}

/// The error of a request whose client sent a newer one before its work started.
pub const SUPERSEDED: &str = "superseded by a newer request";

/// The samples of the through-focus curve.
pub const CURVE_POINTS: usize = 17;

/// The retina of the focus-cue figures and the curve (samples per side, over the view's field).
pub const CURVE_RETINA: usize = 192;

/// The live explorer: a system and a scene folder, and a cache of everything prepared for them.
pub struct Explorer {
    system: Option<String>,
    scene_root: Option<PathBuf>,
    default_scene: String,
    cache: Cache,
    /// The longest a reference image may take by its estimate (s).
    pub max_time: f64,
    /// The most memory a request may need by its estimate (bytes).
    pub max_memory: u64,
}

impl Explorer {
    /// An explorer of `system` (a file or built-in name; `None` is `paper-real`) and the scenes under `scenes`
    /// (a folder, or a scene file whose folder is served and which is the default scene; `None` serves the
    /// built-in scenes only, `paper-real` by default), caching at most `cache_bytes`.
    pub fn new(system: Option<&str>, scenes: Option<&Path>, cache_bytes: u64) -> Result<Self> {
        let (sys, _) = crate::input::load_system(system, "paper-real")?;
        let (scene_root, default_scene) = match scenes {
            None => (None, "paper-real".to_string()),
            Some(p) if p.is_dir() => {
                let root = p.canonicalize().map_err(|e| bad_input(format!("--scene {}: {e}", p.display())))?;
                (Some(root), "paper-real".to_string())
            }
            Some(p) if p.is_file() => {
                let file = p.canonicalize().map_err(|e| bad_input(format!("--scene {}: {e}", p.display())))?;
                let root = file.parent().map(Path::to_path_buf).unwrap_or_default();
                let name = file.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
                (Some(root), name)
            }
            Some(p) => return Err(bad_input(format!("--scene {}: expected a scene folder or a scene file (.toml)", p.display()))),
        };
        let ex = Explorer {
            system: system.map(str::to_string),
            scene_root,
            default_scene,
            cache: Cache::new(cache_bytes),
            max_time: crate::work::DEFAULT_MAX_TIME,
            max_memory: crate::memory::machine_limit(),
        };
        // The default scene must load: a server that cannot show its own scene refuses to start.
        ex.scene(&State::default(), &sys).map_err(|e| bad_input(format!("--scene: {e}")))?;
        Ok(ex)
    }

    /// The cache's counters.
    pub fn stats(&self) -> CacheStats {
        self.cache.stats()
    }

    /// The state's system, overrides applied.
    fn load_system(&self, s: &State) -> Result<(System, String)> {
        let name = match &s.system {
            Some(n) if crate::input::BUILTIN.iter().any(|(b, _)| b == n) => Some(n.clone()),
            Some(n) => {
                let names: Vec<&str> = crate::input::BUILTIN.iter().map(|(b, _)| *b).collect();
                return Err(bad_input(format!("system: `{n}` is not a built-in system (built-in: {})", names.join(", "))));
            }
            None => self.system.clone(),
        };
        let (mut sys, source) = crate::input::load_system(name.as_deref(), "paper-real")?;
        if let Some(g) = s.gap {
            sys = sys.with_gap(g).map_err(|e| bad_input(format!("gap_mm: {e}")))?;
        }
        if let Some(r) = s.relief {
            sys = sys.with_eye_relief(r).map_err(|e| bad_input(format!("relief_mm: {e}")))?;
        }
        if let Some(p) = s.pupil {
            sys = sys.with_pupil(p).map_err(|e| bad_input(format!("pupil_mm: {e}")))?;
        }
        Ok((sys, source))
    }

    /// The path of a scene under the folder, checked: relative, no `..`, and inside the folder once resolved.
    fn scene_path(&self, name: &str) -> Result<PathBuf> {
        let Some(root) = &self.scene_root else {
            return Err(bad_input(format!(
                "scene: `{name}` is not a built-in scene ({}) and the server has no --scene folder",
                BUILTIN_SCENES.join(", ")
            )));
        };
        let p = Path::new(name);
        if name.is_empty() || !p.components().all(|c| matches!(c, Component::Normal(_))) {
            return Err(bad_input(format!("scene: expected a relative path inside the scene folder, without `..`, got `{name}`")));
        }
        inside(root, &root.join(p), "scene")
    }

    /// The state's scene on `sys`, with its depth overrides applied (cached).
    fn scene(&self, s: &State, sys: &System) -> Result<Arc<Scene>> {
        let key = format!("scene|{}", s.scene_key());
        Ok(self
            .cache
            .get(key, || {
                let name = s.scene.clone().unwrap_or_else(|| self.default_scene.clone());
                let mut scene = if BUILTIN_SCENES.contains(&name.as_str())
                    && !self.scene_root.as_ref().is_some_and(|r| r.join(&name).is_file())
                {
                    builtin_scene(&name, sys)?
                } else {
                    let path = self.scene_path(&name)?;
                    let text = optics_core::io::read_text_bounded(&path, optics_core::io::MAX_TEXT_FILE)
                        .map_err(|e| bad_input(format!("scene {name}: {e}")))?;
                    let table: toml::Table = toml::from_str(&text).map_err(|e| bad_input(format!("scene {name}: {}", e.message())))?;
                    if table.contains_key("rgbd") || table.contains_key("points") {
                        return Err(bad_input(format!("scene {name}: only layered scenes ([[layer]]) are served, not [rgbd] or [points]")));
                    }
                    let root = self.scene_root.clone().unwrap_or_default();
                    let image = |p: &Path| -> ii_render::Result<Vec<u8>> {
                        let checked = inside(&root, p, "scene image").map_err(|e| ii_render::Error::Io {
                            path: p.into(),
                            source: std::io::Error::new(std::io::ErrorKind::PermissionDenied, e.to_string()),
                        })?;
                        optics_core::io::read_bounded(&checked, 256 << 20).map_err(|source| ii_render::Error::Io { path: p.into(), source })
                    };
                    Scene::from_toml(&text, &path, sys, &image, self.max_memory).map_err(bad_input)?
                };
                if !s.depths.is_empty() {
                    if s.depths.len() != scene.layers.len() {
                        return Err(bad_input(format!(
                            "depth_mm: expected {} depths (one per layer, nearest first), got {}",
                            scene.layers.len(),
                            s.depths.len()
                        )));
                    }
                    let mut layers = scene.layers.clone();
                    for (l, &z) in layers.iter_mut().zip(&s.depths) {
                        if !(z.is_finite() && z != 0.0) {
                            return Err(bad_input("depth_mm: expected non-zero depths"));
                        }
                        l.z = z;
                    }
                    scene = Scene::new(layers, sys).map_err(|e| bad_input(format!("depth_mm: {e}")))?;
                }
                let bytes = scene.layers.iter().map(|l| l.heap_bytes()).sum::<u64>() + 1024;
                Ok((scene, bytes))
            })?
            .0)
    }

    /// The system's figures and the scene's layers.
    pub fn system(&self, s: &State) -> Result<SystemInfo> {
        let (sys, source) = self.load_system(s)?;
        let scene = self.scene(s, &sys)?;
        let o = ViewOptions::default_for(&sys).map_err(bad_input)?;
        let mut scenes: Vec<String> = BUILTIN_SCENES.iter().map(|s| s.to_string()).collect();
        if let Some(root) = &self.scene_root {
            scenes.extend(scene_files(root));
        }
        Ok(SystemInfo {
            system: crate::system::summary(&sys, &source, scene.layers.len()),
            scene: s.scene.clone().unwrap_or_else(|| self.default_scene.clone()),
            layers: scene.layers.iter().map(|l| LayerInfo { name: layer_name(l), z_m: l.z, voxels: [l.width, l.height] }).collect(),
            scene_warnings: scene.warnings.clone(),
            eye_relief_m: sys.eye_relief,
            pupil_diameter_m: sys.pupil_diameter,
            gap_m: sys.gap,
            retina_field_rad: o.retina.pitch * o.retina.n as f64,
            scenes,
            systems: crate::input::BUILTIN.iter().map(|(n, _)| n.to_string()).collect(),
        })
    }

    /// The elemental image array of the state's scene, with only the state's colours lit (cached).
    pub fn eia(&self, s: &State) -> Result<Arc<Eia>> {
        let (sys, _) = self.load_system(s)?;
        self.eia_on(s, &sys)
    }

    fn eia_on(&self, s: &State, sys: &System) -> Result<Arc<Eia>> {
        let scene = self.scene(s, sys)?;
        Ok(self
            .cache
            .get(format!("eia|{}|{:?}|{:?}", s.scene_key(), s.colour, s.solo), || {
                let t = Instant::now();
                let [nx, ny] = sys.resolution;
                let layers = match &s.solo {
                    None => scene.layers.clone(),
                    Some(name) => match scene.layers.iter().find(|l| layer_name(l) == *name) {
                        Some(l) => vec![l.clone()],
                        None => {
                            let names: Vec<String> = scene.layers.iter().map(layer_name).collect();
                            return Err(bad_input(format!("solo: `{name}` is not a layer of the scene ({})", names.join(", "))));
                        }
                    },
                };
                crate::memory::check("render", nx as u64 * ny as u64 * 3 + sys.lut_bytes(layers.len()), self.max_memory)?;
                let mut rgb = render_eia(sys, layers).map_err(bad_input)?;
                mask(&mut rgb, s.colour);
                let png = optics_core::io::encode_png_rgb8(nx as u32, ny as u32, &rgb)?;
                let bytes = (rgb.len() + png.len()) as u64;
                Ok((Eia { dims: (ny, nx), rgb, png, render_s: t.elapsed().as_secs_f64() }, bytes))
            })?
            .0)
    }

    /// The view options of the state on `sys`: the retina over the default field, the kernel (cached).
    fn options(&self, s: &State, sys: &System, retina: usize) -> Result<ViewOptions> {
        let mut o = ViewOptions::default_for(sys).map_err(bad_input)?;
        let field = o.retina.pitch * o.retina.n as f64;
        o.retina = Retina::spanning(retina, field).map_err(|e| bad_input(format!("retina: {e}")))?;
        o.psf = match s.lens {
            Lens::Ideal => PsfModel::Wave,
            _ => {
                let ctx = crate::Context::new();
                let wl = o.wavelengths;
                let (psf, _) = self.cache.get(format!("kernel|{}", s.kernel_key()), || {
                    let m = match s.kernel() {
                        Kernel::Quantized { levels } => PsfModel::Measured(quantized_psf(sys, levels, &ctx)?),
                        Kernel::Pillars { levels } => PsfModel::PerChannel(pillar_psfs(sys, levels, &wl, &ctx)?),
                        _ => PsfModel::Wave,
                    };
                    let bytes = match &m {
                        PsfModel::Measured(f) => f.data.len() as u64 * 8,
                        PsfModel::PerChannel(c) => c.iter().map(|c| c.focal.data.len() as u64 * 8).sum(),
                        _ => 0,
                    };
                    Ok((m, bytes + 1024))
                })?;
                (*psf).clone()
            }
        };
        Ok(o)
    }

    fn eye(&self, s: &State, sys: &System) -> Result<(Eye, Vec<String>)> {
        let req = crate::view::Request { focus: finite(s.focus), angle: s.angle, ..Default::default() };
        crate::view::eye_of(&req, sys)
            .map_err(|e| bad_input(e.to_string().replace("--focus/--angle/--pupil", "focus_mm/angle_deg/pupil_mm")))
    }

    /// A prepared eye for the state at `retina` samples (cached; whether it was held, and the seconds it took).
    /// One eye serves every colour and scene: it is made with the channels `lit` prepared, prepares others
    /// when an image first needs them, and [`Explorer::recount`] then updates its bytes in the cache.
    fn viewer(&self, s: &State, sys: &System, eye: &Eye, retina: usize, lit: [bool; 3]) -> Result<(Arc<Mutex<Viewer>>, bool, f64)> {
        let t = Instant::now();
        let (v, hit) = self.cache.get(format!("eye|{}", s.viewer_key(retina)), || {
            let opts = self.options(s, sys, retina)?;
            let mut v = Viewer::new(sys, eye, &opts).map_err(|e| bad_input(format!("focus_mm/angle_deg/pupil_mm: {e}")))?;
            v.prepare(lit).map_err(|e| bad_input(format!("focus_mm/angle_deg/pupil_mm: {e}")))?;
            let bytes = v.heap_bytes() + 4096;
            Ok((Mutex::new(v), bytes))
        })?;
        Ok((v, hit, if hit { 0.0 } else { t.elapsed().as_secs_f64() }))
    }

    /// Count a cached eye's bytes again (after an image that prepared another channel).
    fn recount(&self, s: &State, retina: usize, v: &Viewer) {
        self.cache.resize(&format!("eye|{}", s.viewer_key(retina)), v.heap_bytes() + 4096);
    }

    /// The retinal image of the state (cached). `cancelled` is asked before the work starts: a superseded
    /// request returns an error without computing.
    pub fn view(&self, s: &State, cancelled: &dyn Fn() -> bool) -> Result<Arc<View>> {
        let (sys, _) = self.load_system(s)?;
        let rays = if s.method == Method::Reference { s.rays } else { 0 }; // the fast image has no rays
        let key = format!("view|{}|{}|{:?}|{rays}|{:?}", s.scene_key(), s.eye_key(s.retina), s.method, s.solo);
        Ok(self
            .cache
            .get(key, || {
                if cancelled() {
                    return Err(failed(SUPERSEDED));
                }
                let view = match s.method {
                    Method::Fast => self.fast(s, &sys)?,
                    Method::Reference => self.reference(s, &sys)?,
                };
                let bytes = (view.image.len() * 8 + view.png.len()) as u64 + 4096;
                Ok((view, bytes))
            })?
            .0)
    }

    fn fast(&self, s: &State, sys: &System) -> Result<View> {
        let eia = self.eia_on(s, sys)?;
        let (eye, warnings) = self.eye(s, sys)?;
        let (viewer, eye_cached, prepare_s) = self.viewer(s, sys, &eye, s.retina, lit(&eia.rgb))?;
        let t = Instant::now();
        let img = {
            let mut v = viewer.lock().unwrap_or_else(|p| p.into_inner());
            let img = v.image(&eia.rgb).map_err(bad_input)?;
            self.recount(s, s.retina, &v);
            img
        };
        let image_s = t.elapsed().as_secs_f64();
        self.finish(s, sys, &eye, img, warnings, eye_cached, prepare_s, image_s, None)
    }

    fn reference(&self, s: &State, sys: &System) -> Result<View> {
        let eia = self.eia_on(s, sys)?;
        let (eye, warnings) = self.eye(s, sys)?;
        let opts = self.options(s, sys, s.retina)?;
        let samples = (s.retina as f64).powi(2);
        crate::work::check(
            &format!("method=reference ({} rays per retinal sample, {samples} samples)", s.rays),
            samples * s.rays as f64 * crate::work::REFERENCE_RAY_S / crate::work::threads(crate::Context::new().parallelism),
            self.max_time,
        )?;
        let t = Instant::now();
        let img = ii_view::reference::ray_sampled(sys, &eye, &eia.rgb, &opts, s.rays, true).map_err(bad_input)?;
        let image_s = t.elapsed().as_secs_f64();
        let fast = self.view(&State { method: Method::Fast, ..s.clone() }, &|| false)?;
        let lum = |d: &Array3<f64>| d.sum_axis(ndarray::Axis(0));
        let err = ii_view::metrics::relative_l2(&lum(&fast.image), &lum(&img.data));
        self.finish(s, sys, &eye, img, warnings, false, 0.0, image_s, Some(err))
    }

    #[allow(clippy::too_many_arguments)]
    fn finish(
        &self,
        s: &State,
        sys: &System,
        eye: &Eye,
        img: RetinalImage,
        mut warnings: Vec<String>,
        eye_cached: bool,
        prepare_s: f64,
        image_s: f64,
        err: Option<f64>,
    ) -> Result<View> {
        let scene = self.scene(s, sys)?;
        warnings.extend(scene.warnings.iter().cloned());
        warnings.extend(img.warnings());
        warnings.sort();
        warnings.dedup();
        let retina = img.retina;
        let glyphs = scene
            .layers
            .iter()
            .map(|l| {
                let (w, ideal) = glyph_window(l, eye, &retina);
                let ideal_gradient_energy_px = ii_view::metrics::gradient_energy(&ideal, 1.0, w);
                GlyphWindow { name: layer_name(l), z_m: l.z, window_px: [w.r0, w.r1, w.c0, w.c1], ideal_gradient_energy_px }
            })
            .collect();
        let png = display_png(&img.data)?;
        let peak = img.data.iter().fold(0.0f64, |m, &v| m.max(v));
        let info = ViewInfo {
            method: s.method,
            focus_z_m: finite(eye.accommodation_z),
            vergence_per_m: eye.vergence(),
            view_angle_rad: s.angle,
            pupil_diameter_m: eye.pupil_diameter,
            retina: RetinaInfo { samples: retina.n, pitch_rad: retina.pitch },
            peak,
            models: img.models.clone(),
            diagnostics: img.diagnostics.iter().map(Diagnostics::from).collect(),
            warnings,
            glyphs,
            eye_cached,
            prepare_s,
            image_s,
            rel_l2_fast_vs_reference: err,
            rays: err.map(|_| s.rays),
        };
        Ok(View { info, image: img.data, png })
    }

    /// Each glyph's sharpness at the state's accommodation and the through-focus curve (cached apart: moving
    /// the accommodation recomputes one point). Both on a [`CURVE_RETINA`]-sample retina over the view's field,
    /// each glyph imaged alone in the state's colours. `cancelled` is asked between the curve's points.
    pub fn focus(&self, s: &State, cancelled: &dyn Fn() -> bool) -> Result<Focus> {
        let t = Instant::now();
        let (sys, _) = self.load_system(s)?;
        let scene = self.scene(s, &sys)?;
        let singles = self.singles(s, &sys, &scene)?;
        let point = |z: f64, cached: bool| -> Result<Vec<f64>> {
            let st = State { focus: z, ..s.clone() };
            let (eye, _) = self.eye(&st, &sys)?;
            let opts = self.options(&st, &sys, CURVE_RETINA)?;
            let run = |v: &mut Viewer| -> Result<Vec<f64>> {
                let each = scene.layers.iter().zip(singles.iter());
                each.map(|(l, e)| Ok(glyph_metrics(v, l, e, &opts.retina).map_err(bad_input)?.sharpness)).collect()
            };
            if cached {
                // The current accommodation's eye is kept: dragging back to it costs nothing.
                let lit = singles.iter().map(|e| lit(e)).fold([false; 3], |a, b| [a[0] | b[0], a[1] | b[1], a[2] | b[2]]);
                let (v, _, _) = self.viewer(&st, &sys, &eye, CURVE_RETINA, lit)?;
                let mut v = v.lock().unwrap_or_else(|p| p.into_inner());
                let out = run(&mut v);
                self.recount(&st, CURVE_RETINA, &v);
                out
            } else {
                // One thread: the curve runs behind the images, and leaves the rayon pool to them.
                let opts = ViewOptions { parallelism: optics_core::fft::Parallelism::Sequential, ..opts.clone() };
                run(&mut Viewer::new(&sys, &eye, &opts).map_err(bad_input)?)
            }
        };
        let (eye, _) = self.eye(s, &sys)?;
        let relief = eye.pupil_centre().2;
        let vergence = |z: f64| if z.is_finite() { 1.0 / (relief - z) } else { 0.0 };
        let now = point(s.focus, true)?;
        let key = format!("curve|{}|{}", s.scene_key(), State { focus: 0.0, ..s.clone() }.eye_key(CURVE_RETINA));
        let (curve, curve_cached) = self.cache.get(key, || {
            let vs: Vec<f64> = scene.layers.iter().map(|l| vergence(l.z)).collect();
            let (lo, hi) = vs.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| (a.min(v), b.max(v)));
            let span = (hi - lo).max(1.0);
            let (lo, hi) = ((lo - 0.5 * span).max(0.0), hi + 0.5 * span);
            let vergences: Vec<f64> = (0..CURVE_POINTS).map(|i| lo + (hi - lo) * i as f64 / (CURVE_POINTS - 1) as f64).collect();
            let mut sharp = vec![Vec::new(); scene.layers.len()];
            let mut zs = Vec::new();
            for &v in &vergences {
                if cancelled() {
                    return Err(failed(SUPERSEDED));
                }
                let z = if v > 0.0 { relief - 1.0 / v } else { f64::NEG_INFINITY };
                zs.push(z);
                for (k, x) in point(z, false)?.into_iter().enumerate() {
                    sharp[k].push(x);
                }
            }
            let bytes = (vergences.len() * (2 + sharp.len()) * 8) as u64 + 1024;
            Ok((Curve { vergence_per_m: vergences, z_m: zs, sharpness: sharp }, bytes))
        })?;
        let glyphs: Vec<GlyphSharpness> = scene
            .layers
            .iter()
            .zip(&now)
            .map(|(l, &x)| GlyphSharpness { name: layer_name(l), z_m: l.z, vergence_per_m: vergence(l.z), sharpness: x })
            .collect();
        let best = glyphs.iter().max_by(|a, b| a.sharpness.total_cmp(&b.sharpness)).map(|g| g.name.clone()).unwrap_or_default();
        let ratio = (glyphs.len() == 2).then(|| {
            let (a, b) = (glyphs[0].sharpness, glyphs[1].sharpness);
            a.max(b) / a.min(b).max(1e-12)
        });
        Ok(Focus {
            focus_z_m: finite(s.focus),
            vergence_per_m: vergence(s.focus),
            glyphs,
            sharper: best,
            ratio,
            curve: (*curve).clone(),
            definition: format!(
                "sharpness: normalised gradient energy sum|grad I|^2 / sum I^2 over the glyph's window, relative to its ideal (pinhole-eye) image, each glyph imaged alone in the chosen colours on a {CURVE_RETINA}-sample retina over the view's field; ratio: the sharper glyph's over the other's; the curve: {CURVE_POINTS} accommodations evenly spaced in dioptres from the pupil"
            ),
            seconds: t.elapsed().as_secs_f64(),
            curve_cached,
        })
    }

    /// Each layer's elemental image array alone, in the state's colours (cached).
    fn singles(&self, s: &State, sys: &System, scene: &Scene) -> Result<Arc<Vec<Vec<u8>>>> {
        Ok(self
            .cache
            .get(format!("singles|{}|{:?}", s.scene_key(), s.colour), || {
                let all: Vec<Vec<u8>> = scene
                    .layers
                    .iter()
                    .map(|l| {
                        let mut e = render_eia(sys, vec![l.clone()]).map_err(bad_input)?;
                        mask(&mut e, s.colour);
                        Ok(e)
                    })
                    .collect::<Result<_>>()?;
                let bytes = all.iter().map(|e| e.len() as u64).sum();
                Ok((all, bytes))
            })?
            .0)
    }
}

/// `p` resolved, refused unless it lies inside `root` (already resolved).
fn inside(root: &Path, p: &Path, what: &str) -> Result<PathBuf> {
    let real = p.canonicalize().map_err(|e| bad_input(format!("{what} {}: {e}", p.strip_prefix(root).unwrap_or(p).display())))?;
    if !real.starts_with(root) {
        return Err(bad_input(format!("{what} {}: resolves outside the scene folder", p.strip_prefix(root).unwrap_or(p).display())));
    }
    Ok(real)
}

/// The scene files under `root` and its sub-folders one deep, relative, sorted.
fn scene_files(root: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let list = |dir: &Path| std::fs::read_dir(dir).into_iter().flatten().flatten().map(|e| e.path()).collect::<Vec<_>>();
    for p in list(root) {
        if p.is_dir() {
            out.extend(list(&p).into_iter().filter(|q| q.extension().is_some_and(|e| e == "toml")));
        } else if p.extension().is_some_and(|e| e == "toml") {
            out.push(p);
        }
    }
    let mut names: Vec<String> =
        out.iter().filter_map(|p| p.strip_prefix(root).ok()).map(|p| p.to_string_lossy().replace('\\', "/")).collect();
    names.sort();
    names
}

fn layer_name(l: &Layer) -> String {
    Path::new(&l.source).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| l.source.clone())
}

/// The channels (R, G, B) an RGB buffer has any light in.
fn lit(rgb: &[u8]) -> [bool; 3] {
    let mut on = [false; 3];
    for px in rgb.chunks_exact(3) {
        for (o, &v) in on.iter_mut().zip(px) {
            *o |= v != 0;
        }
        if on == [true; 3] {
            break;
        }
    }
    on
}

/// Zero the channels a colour leaves out.
fn mask(rgb: &mut [u8], colour: Colour) {
    let keep = colour.channels();
    if keep == [true; 3] {
        return;
    }
    for px in rgb.chunks_exact_mut(3) {
        for (v, k) in px.iter_mut().zip(keep) {
            if !k {
                *v = 0;
            }
        }
    }
}

/// The sRGB transfer function of a linear value in [0, 1], as an 8-bit code.
fn srgb8(v: f64) -> u8 {
    let v = v.clamp(0.0, 1.0);
    let e = if v <= 0.003_130_8 { 12.92 * v } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 };
    (e * 255.0).round() as u8
}

/// An 8-bit sRGB PNG of a linear `(3, n, n)` irradiance (1 = an in-focus white layer; clipped above).
pub fn display_png(data: &Array3<f64>) -> Result<Vec<u8>> {
    let (_, h, w) = data.dim();
    let table: Vec<u8> = (0..4096).map(|i| srgb8(i as f64 / 4095.0)).collect();
    let mut rgb = vec![0u8; h * w * 3];
    for ch in 0..3 {
        for (i, v) in data.index_axis(ndarray::Axis(0), ch).iter().enumerate() {
            rgb[i * 3 + ch] = table[(v.clamp(0.0, 1.0) * 4095.0).round() as usize];
        }
    }
    Ok(optics_core::io::encode_png_rgb8(w as u32, h as u32, &rgb)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small(pairs: &[(&str, &str)]) -> State {
        let mut all = vec![("retina", "96")];
        all.extend_from_slice(pairs);
        State::from_pairs(&all).unwrap()
    }

    #[test]
    fn query_pairs_parse_and_bad_ones_name_their_key() {
        let s = State::from_pairs(&[("focus_mm", "-46.25"), ("angle_deg", "2"), ("depth_mm", "-30,-50"), ("colour", "green")]).unwrap();
        assert_eq!(s.focus, -46.25e-3);
        assert!((s.angle - 2f64.to_radians()).abs() < 1e-15);
        assert_eq!(s.depths, vec![-30e-3, -50e-3]);
        assert_eq!(s.colour, Colour::Green);
        assert_eq!(State::from_pairs(&[("focus_mm", "inf")]).unwrap().focus, f64::NEG_INFINITY);
        for (k, v, starts) in [
            ("focus_mm", "x", "focus_mm: expected a number of millimetres"),
            ("angle_deg", "90", "angle_deg: expected degrees within +-60"),
            ("lens", "glass", "lens: expected ideal, quantized or pillars"),
            ("retina", "5000", "retina: expected a whole number from 16 to 1024"),
            ("nope", "1", "nope: unknown parameter"),
        ] {
            let e = State::from_pairs(&[(k, v)]).unwrap_err();
            assert!(e.is_input() && e.to_string().starts_with(starts), "{e}");
        }
        let e = State::from_pairs(&[("gap_mm", "5"), ("gap_mm", "6")]).unwrap_err();
        assert_eq!(e.to_string(), "gap_mm: given more than once");
    }

    /// The explorer's image is `metaii view`'s for the same request, bit for bit, and a second request is
    /// answered from the cache.
    #[test]
    fn the_view_equals_the_view_command_and_is_cached() {
        let ex = Explorer::new(None, None, 512 << 20).unwrap();
        let s = small(&[("focus_mm", "-46.25"), ("angle_deg", "1")]);
        let a = ex.view(&s, &|| false).unwrap();
        let req = crate::view::Request {
            focus: Some(-46.25e-3),
            angle: 1f64.to_radians(),
            optics: crate::view::Optics { retina: 96, ..Default::default() },
            ..Default::default()
        };
        let cli = crate::view::run(&req, &crate::Context::new()).unwrap();
        assert_eq!(a.image, cli.image);
        assert!(!a.info.eye_cached);
        let before = ex.stats();
        let b = ex.view(&s, &|| true).unwrap();
        assert!(Arc::ptr_eq(&a, &b), "answered from the cache, not recomputed (nor cancelled)");
        assert_eq!(ex.stats().hits, before.hits + 1);
        // A new accommodation reuses nothing of the eye but the table; the same eye in green reuses the table.
        let e = ex.view(&small(&[("focus_mm", "-46.25"), ("angle_deg", "1"), ("colour", "green")]), &|| false).unwrap();
        assert!(e.image.index_axis(ndarray::Axis(0), 0).iter().all(|&v| v == 0.0), "red is not simulated in green");
        assert_eq!(e.image.index_axis(ndarray::Axis(0), 1), a.image.index_axis(ndarray::Axis(0), 1));
        // One layer alone is the view of that layer's own table.
        let solo = ex.view(&small(&[("focus_mm", "-46.25"), ("angle_deg", "1"), ("solo", "d")]), &|| false).unwrap();
        let peak = |v: &View| v.image.iter().fold(0.0f64, |m, &x| m.max(x));
        assert!(peak(&solo) > 0.0 && solo.image != a.image);
        let e = ex.view(&small(&[("solo", "x")]), &|| false).unwrap_err();
        assert_eq!(e.to_string(), "solo: `x` is not a layer of the scene (three, d)");
        // A superseded request computes nothing.
        let e = ex.view(&small(&[("focus_mm", "-40")]), &|| true).unwrap_err();
        assert!(e.to_string().contains("superseded"), "{e}");
    }

    /// The cache keeps within its limit, evicting the least recently used entry first.
    #[test]
    fn the_cache_is_bounded_and_evicts_the_oldest() {
        let c = Cache::new(100);
        for k in 0..5 {
            c.get(format!("k{k}"), || Ok((k, 30))).unwrap();
        }
        let st = c.stats();
        assert_eq!((st.entries, st.bytes, st.evictions), (3, 90, 2));
        assert!(c.get("k4".into(), || Ok((99, 30))).unwrap().1, "the newest is held");
        assert!(!c.get("k0".into(), || Ok((0, 30))).unwrap().1, "the oldest was evicted");
        assert!(!c.get("big".into(), || Ok((0, 1000))).unwrap().1);
        // An entry that grows is recounted, and the others make room.
        c.resize("k4", 80);
        let st = c.stats();
        assert!(st.bytes <= 100 && c.get("k4".into(), || Ok((0, 1))).unwrap().1, "{st:?}");
        assert!(c.stats().bytes <= 100);
        let e = c.get::<i32>("bad".into(), || Err(bad_input("x: no"))).unwrap_err();
        assert!(e.is_input());
        // A computation another request's cancellation stopped is not the waiting request's answer: it computes.
        let c = Arc::new(Cache::new(100));
        let (started, release) = (Arc::new(std::sync::Barrier::new(2)), Arc::new(std::sync::Barrier::new(2)));
        let first = {
            let (c, started, release) = (c.clone(), started.clone(), release.clone());
            std::thread::spawn(move || {
                c.get::<i32>("k".into(), || {
                    started.wait();
                    release.wait();
                    Err(failed(SUPERSEDED))
                })
            })
        };
        started.wait();
        let second = {
            let c = c.clone();
            std::thread::spawn(move || c.get::<i32>("k".into(), || Ok((7, 1))))
        };
        std::thread::sleep(std::time::Duration::from_millis(50)); // the second is waiting on the first's slot
        release.wait();
        assert_eq!(first.join().unwrap().unwrap_err().to_string(), SUPERSEDED);
        assert_eq!(*second.join().unwrap().unwrap().0, 7);
    }

    /// Accommodated on the "3" plane the "3" is the sharper glyph, on the "D" plane the "D"; the curve's
    /// sample nearest each glyph's plane favours that glyph.
    #[test]
    fn the_focus_figures_follow_the_accommodation() {
        let ex = Explorer::new(None, None, 512 << 20).unwrap();
        let on3 = ex.focus(&small(&[("focus_mm", "-36.25")]), &|| false).unwrap();
        let ond = ex.focus(&small(&[("focus_mm", "-46.25")]), &|| false).unwrap();
        assert_eq!((on3.sharper.as_str(), ond.sharper.as_str()), ("three", "d"));
        assert!(on3.ratio.unwrap() > 1.2 && ond.ratio.unwrap() > 1.0, "{:?} {:?}", on3.ratio, ond.ratio);
        assert!(!on3.curve_cached && ond.curve_cached, "the curve does not depend on the accommodation");
        assert_eq!(on3.curve.vergence_per_m.len(), CURVE_POINTS);
        for (k, g) in on3.glyphs.iter().enumerate() {
            let c = &on3.curve;
            let i = (0..CURVE_POINTS)
                .min_by(|&a, &b| (c.vergence_per_m[a] - g.vergence_per_m).abs().total_cmp(&(c.vergence_per_m[b] - g.vergence_per_m).abs()))
                .unwrap();
            assert!(c.sharpness[k][i] > c.sharpness[1 - k][i], "{} at {} D", g.name, c.vergence_per_m[i]);
        }
    }

    #[test]
    fn scenes_outside_the_folder_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path().join("scenes");
        std::fs::create_dir_all(root.join("sub")).unwrap();
        let data = crate::input::test_data::data_path("scenes");
        std::fs::copy(data.join("paper-real/three.png"), root.join("sub/three.png")).unwrap();
        std::fs::copy(data.join("paper-real/three.png"), dir.path().join("outside.png")).unwrap();
        std::fs::write(root.join("one.toml"), "[[layer]]\nimage = \"sub/three.png\"\nz = \"-36.25mm\"\npitch = \"auto\"\n").unwrap();
        std::fs::write(root.join("escape.toml"), "[[layer]]\nimage = \"../outside.png\"\nz = \"-36.25mm\"\npitch = \"auto\"\n").unwrap();
        let ex = Explorer::new(None, Some(&root), 64 << 20).unwrap();
        let info = ex.system(&State { scene: Some("one.toml".into()), ..small(&[]) }).unwrap();
        assert_eq!(info.layers.len(), 1);
        assert!(info.scenes.contains(&"one.toml".to_string()) && info.scenes.contains(&"paper-real".to_string()));
        for (name, says) in [
            ("../outside.png", "scene: expected a relative path inside the scene folder"),
            ("/etc/passwd", "scene: expected a relative path inside the scene folder"),
            ("sub/../one.toml", "scene: expected a relative path inside the scene folder"),
            ("escape.toml", "resolves outside the scene folder"),
            ("missing.toml", "scene missing.toml:"),
        ] {
            let e = ex.system(&State { scene: Some(name.into()), ..small(&[]) }).unwrap_err();
            assert!(e.is_input() && e.to_string().contains(says), "{name}: {e}");
        }
        let e = Explorer::new(None, None, 1 << 20).unwrap().system(&State { scene: Some("one.toml".into()), ..small(&[]) }).unwrap_err();
        assert!(e.to_string().contains("no --scene folder"), "{e}");
    }

    #[test]
    fn depths_and_overrides_are_checked() {
        let ex = Explorer::new(None, None, 64 << 20).unwrap();
        let e = ex.system(&small(&[("depth_mm", "-30")])).unwrap_err();
        assert!(e.to_string().starts_with("depth_mm: expected 2 depths"), "{e}");
        let info = ex.system(&small(&[("depth_mm", "-30,-60"), ("gap_mm", "5.2")])).unwrap();
        assert_eq!(info.layers.iter().map(|l| l.z_m).collect::<Vec<_>>(), vec![-30e-3, -60e-3]);
        assert!((info.gap_m - 5.2e-3).abs() < 1e-15);
        let e = ex.system(&small(&[("pupil_mm", "-1")])).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("pupil_mm"), "{e}");
        let e = ex.view(&small(&[("focus_mm", "30")]), &|| false).unwrap_err();
        assert!(e.is_input() && e.to_string().starts_with("focus_mm/angle_deg/pupil_mm"), "{e}");
    }
}
