//! The paper's focus-cue and motion-parallax experiment (Sec. 3.1, Fig. 3b-g): glyphs at two depths, the eye
//! accommodated at each, viewed from several angles.
//!
//! The elemental image array of each glyph alone and of the whole scene is rendered by the look-up table
//! ([`ii_render::lut::SeparableLut`]); the glyphs are imaged separately (the imaging is incoherent, so the
//! scene's image is their sum up to occlusion) for the per-glyph figures, and together for the pictures.
//! Per case and glyph: the sharpness of [`crate::metrics`] and the centroid, both over the glyph's window
//! (its ideal image's bounding box grown by [`GLYPH_MARGIN`] of its larger side: the repeated images that
//! neighbouring elemental images form through each lens, `kappa p = p (1 - z_e A) / g` away in angle, stay outside). The parallax is the change of the relative angle of the first glyph against the
//! second between the first and the last view: predicted from the glyphs' light-weighted centres seen from
//! the pupil centre, and measured on the simulated centroids.

use crate::eye::{Eye, Retina};
use crate::image::{RetinalImage, ViewOptions};
use crate::metrics::{Window, centroid, gradient_energy, ideal_image, layer_centroid, seen_angle_x};
use crate::multiplex::{Imager, Multiplexed, Part};
use crate::{Error, Result};
use ii_render::lut::{Calibration, SeparableLut};
use ii_render::scene::{Layer, Scene};
use ii_render::system::System;
use ndarray::Array2;

/// How far a glyph's window extends beyond its ideal image, as a fraction of its larger side.
pub const GLYPH_MARGIN: f64 = 0.1;

/// One glyph's figures in one case.
#[derive(Clone, Debug, PartialEq)]
pub struct GlyphMetrics {
    /// The glyph's name (its layer's source).
    pub name: String,
    /// Its layer depth, metres.
    pub z: f64,
    /// Normalised gradient energy relative to its ideal image (1 = as sharp as the scene).
    pub sharpness: f64,
    /// Normalised gradient energy of the simulated image, 1/rad^2.
    pub gradient_energy: f64,
    /// Simulated centroid `(psi_x, psi_y)`, radians.
    pub centroid: (f64, f64),
    /// Where a pinhole eye sees its light-weighted centre, `psi_x`, radians.
    pub predicted_x: f64,
}

/// One accommodation and view.
#[derive(Clone, Debug)]
pub struct FocusCase {
    /// Accommodated plane, metres.
    pub accommodation_z: f64,
    /// View angle, radians.
    pub view_angle: f64,
    /// Per glyph.
    pub glyphs: Vec<GlyphMetrics>,
    /// The whole scene's retinal image.
    pub image: RetinalImage,
}

/// The experiment's result.
#[derive(Clone, Debug)]
pub struct FocusCue {
    /// Every case, accommodation-major.
    pub cases: Vec<FocusCase>,
    /// The view angles, radians.
    pub angles: Vec<f64>,
    /// The accommodations, metres.
    pub accommodations: Vec<f64>,
    /// Predicted relative shift of glyph 0 against glyph 1 between the first and last views, radians.
    pub parallax_predicted: f64,
    /// Simulated relative shift, per accommodation.
    pub parallax_simulated: Vec<f64>,
}

impl FocusCue {
    /// The case for accommodation `ia` and view `iv`.
    pub fn case(&self, ia: usize, iv: usize) -> &FocusCase {
        &self.cases[ia * self.angles.len() + iv]
    }
}

/// Render a scene's elemental image array (RGB bytes) with the separable look-up table.
pub fn render_eia(sys: &System, layers: Vec<Layer>) -> Result<Vec<u8>> {
    let scene = Scene::new(layers, sys)?;
    let lut = SeparableLut::build(sys, &scene.layers, &Calibration::default())?;
    let mut eia = vec![0u8; sys.resolution[0] * sys.resolution[1] * 3];
    lut.render(&scene, &mut eia)?;
    Ok(eia)
}

/// One glyph's window on the retina: its ideal (pinhole-eye) image's bounding box grown by [`GLYPH_MARGIN`]
/// of its larger side, with that ideal image.
pub fn glyph_window(layer: &Layer, eye: &Eye, retina: &Retina) -> (Window, Array2<f64>) {
    let ideal = ideal_image(layer, eye, retina);
    let win = Window::around(&ideal, 0.0, GLYPH_MARGIN).unwrap_or_else(|| Window::all(&ideal));
    (win, ideal)
}

/// The figures of `layer` imaged alone (`single` is its elemental image array) by `viewer`: the sharpness
/// against its ideal image and the centroid, over its [`glyph_window`] (`predicted_x` is left NaN).
pub fn glyph_metrics(viewer: &mut impl Imager, layer: &Layer, single: &[u8], retina: &Retina) -> Result<GlyphMetrics> {
    let img = viewer.image(single)?.luminance();
    Ok(glyph_metrics_of(&img, layer, viewer.eye(), retina))
}

/// [`glyph_metrics`] of `img`, the luminance of `layer` imaged alone for `eye`.
pub fn glyph_metrics_of(img: &Array2<f64>, layer: &Layer, eye: &Eye, retina: &Retina) -> GlyphMetrics {
    let (win, ideal) = glyph_window(layer, eye, retina);
    let g_sim = gradient_energy(img, retina.pitch, win);
    let g_ideal = gradient_energy(&ideal, retina.pitch, win);
    GlyphMetrics {
        name: layer.source.clone(),
        z: layer.z,
        sharpness: if g_ideal > 0.0 { g_sim / g_ideal } else { 0.0 },
        gradient_energy: g_sim,
        centroid: centroid(img, retina, win).unwrap_or((f64::NAN, f64::NAN)),
        predicted_x: f64::NAN,
    }
}

/// Run the experiment for `glyphs` (at least two layers; the first is "near"), at `accommodations` (plane z)
/// and `angles` (at least two views).
pub fn focus_cue(sys: &System, glyphs: &[Layer], accommodations: &[f64], angles: &[f64], opts: &ViewOptions) -> Result<FocusCue> {
    focus_cue_multiplexed(&[Part { system: sys.clone(), options: opts.clone(), weight: 1.0 }], glyphs, accommodations, angles)
}

/// [`focus_cue`] through a multiplexed array ([`crate::multiplex`]); one part is the single array, bit for bit.
pub fn focus_cue_multiplexed(parts: &[Part], glyphs: &[Layer], accommodations: &[f64], angles: &[f64]) -> Result<FocusCue> {
    crate::multiplex::check_parts(parts)?;
    let (sys, opts) = (&parts[0].system, &parts[0].options);
    if glyphs.len() < 2 {
        return Err(Error::invalid("glyphs", "at least two layers", format!("{}", glyphs.len())));
    }
    if angles.len() < 2 || accommodations.is_empty() {
        return Err(Error::invalid("views", "at least two view angles and one accommodation", ""));
    }
    let single: Vec<Vec<u8>> = glyphs.iter().map(|l| render_eia(sys, vec![l.clone()])).collect::<Result<_>>()?;
    let both = render_eia(sys, glyphs.to_vec())?;
    let centres: Vec<(f64, f64)> = glyphs
        .iter()
        .map(|l| layer_centroid(l).ok_or_else(|| Error::invalid(l.source.clone(), "a glyph with some lit voxels", "")))
        .collect::<Result<_>>()?;
    let mut cases = Vec::new();
    for &z_acc in accommodations {
        for &angle in angles {
            let eye = Eye::of_system(sys, z_acc).at_angle(angle);
            let mut viewer = Multiplexed::new(parts, &eye)?;
            let mut metrics = Vec::new();
            for (i, layer) in glyphs.iter().enumerate() {
                let mut m = glyph_metrics(&mut viewer, layer, &single[i], &opts.retina)?;
                m.predicted_x = seen_angle_x(&eye, centres[i].0, layer.z);
                metrics.push(m);
            }
            let image = viewer.image(&both)?;
            cases.push(FocusCase { accommodation_z: z_acc, view_angle: angle, glyphs: metrics, image });
        }
    }
    let nv = angles.len();
    let rel = |c: &FocusCase, sim: bool| {
        let (a, b) = (&c.glyphs[0], &c.glyphs[1]);
        if sim { a.centroid.0 - b.centroid.0 } else { a.predicted_x - b.predicted_x }
    };
    let parallax_predicted = rel(&cases[nv - 1], false) - rel(&cases[0], false);
    let parallax_simulated = (0..accommodations.len()).map(|ia| rel(&cases[ia * nv + nv - 1], true) - rel(&cases[ia * nv], true)).collect();
    Ok(FocusCue { cases, angles: angles.to_vec(), accommodations: accommodations.to_vec(), parallax_predicted, parallax_simulated })
}

/// A grey picture of a luminance image scaled to `[0, 1]` by `scale` (for contact sheets).
pub fn scaled(img: &Array2<f64>, scale: f64) -> Array2<f64> {
    img.mapv(|v| (v * scale).clamp(0.0, 1.0))
}
