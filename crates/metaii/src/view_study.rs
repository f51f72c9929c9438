//! `metaii bench view` and `metaii study view`: the retinal-image simulator's speed, and its accuracy
//! against time beside the references, with the failure regions swept.

use crate::inputs::{load_system, out_dir, print_json, write_json};
use crate::render::median_seconds;
use anyhow::Result;
use ii_render::scene::{Layer, Scene};
use ii_render::system::{DepthPlane, System};
use ii_view::eye::{Eye, Retina};
use ii_view::focus::{focus_cue, render_eia};
use ii_view::image::{PsfModel, ViewOptions, Viewer, retinal_image};
use ii_view::metrics::relative_l2;
use ii_view::reference::ray_sampled;
use indicatif::{ProgressBar, ProgressStyle};
use optics_core::plot::{LineChart, Series};
use serde_json::{Value, json};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `metaii bench view`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Timed runs of the fast method (the reference runs twice).
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Pupil rays per retinal sample of the reference.
    #[arg(long, default_value_t = 400)]
    pub rays: usize,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `metaii study view`.
#[derive(clap::Args, Debug)]
pub struct StudyArgs {
    /// Output directory (the committed charts live in docs/view/).
    #[arg(long, default_value = "out/study-view")]
    pub out: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

fn paper() -> Result<(System, Vec<Layer>, f64)> {
    let (sys, _) = load_system(Some("paper-real"), "paper-real")?;
    let path = crate::inputs::data_path("scenes/paper-real.toml");
    let layers = Scene::from_file(&path, &sys)?.layers;
    let DepthPlane::Finite { z } = sys.central_depth_plane() else { anyhow::bail!("the paper's system has a finite central depth plane") };
    Ok((sys, layers, z))
}

/// Run `metaii bench view`.
pub fn bench(a: BenchArgs) -> Result<()> {
    if a.runs == 0 || a.rays == 0 {
        return Err(crate::bad_input("--runs/--rays: expected at least 1"));
    }
    let (sys, layers, cdp) = paper()?;
    let eia = render_eia(&sys, layers.clone())?;
    let opts = ViewOptions::default_for(&sys)?;
    let eye = Eye::of_system(&sys, cdp);
    // One image from nothing (kernel, mapping and white peak included), and one more image seen by a
    // prepared eye (the cost per frame of a sequence).
    let fresh = median_seconds(1, a.runs, || Ok(retinal_image(&sys, &eye, &eia, &opts).map(|_| ())?))?;
    let mut viewer = Viewer::new(&sys, &eye, &opts)?;
    let cached = median_seconds(1, a.runs, || Ok(viewer.image(&eia).map(|_| ())?))?;
    let angles = [-1f64.to_radians(), 0.0, 1f64.to_radians()];
    let set = median_seconds(0, a.runs.min(3), || Ok(focus_cue(&sys, &layers, &[layers[0].z, layers[1].z], &angles, &opts).map(|_| ())?))?;
    let bar = ProgressBar::new(2);
    bar.set_style(
        ProgressStyle::with_template("reference {bar:20} {pos}/{len} {elapsed}").unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut reference = None;
    let reference_s = median_seconds(0, 2, || {
        reference = Some(ray_sampled(&sys, &eye, &eia, &opts, a.rays, true)?);
        bar.inc(1);
        Ok(())
    })?;
    bar.finish_and_clear();
    let fast = retinal_image(&sys, &eye, &eia, &opts)?;
    let err = reference.map(|r| relative_l2(&fast.luminance(), &r.luminance())).unwrap_or(f64::NAN);
    let v = json!({
        "samples": opts.retina.n, "median_image_s": fresh, "median_prepared_image_s": cached, "focus_cue_set_s": set,
        "focus_cue_images": 3 * angles.len() * 2,
        "reference_median_image_s": reference_s, "reference_rays": a.rays, "speedup_vs_reference": reference_s / fresh,
        "rel_l2_fast_vs_reference": err, "threads": rayon::current_num_threads(),
    });
    if a.json {
        print_json(&v)
    } else {
        println!(
            "retinal image {n} x {n}: {:.1} ms from nothing, {:.1} ms with a prepared eye; focus-cue set ({} images) {:.2} s\nray-sampled reference ({} rays): {:.2} s ({:.0}x slower); relative L2 difference {:.4}",
            fresh * 1e3,
            cached * 1e3,
            3 * angles.len() * 2,
            set,
            a.rays,
            reference_s,
            reference_s / fresh,
            err,
            n = opts.retina.n
        );
        Ok(())
    }
}

/// Run `metaii study view`.
pub fn study(a: StudyArgs) -> Result<()> {
    let t_all = Instant::now();
    let dir = out_dir(&a.out)?;
    let (sys, layers, cdp) = paper()?;
    let eia = render_eia(&sys, layers.clone())?;
    let mut opts = ViewOptions::default_for(&sys)?;
    opts.retina = Retina::spanning(192, opts.retina.pitch * opts.retina.n as f64)?;
    let rays = [25usize, 50, 100, 200, 400, 800];
    let truth_rays = 3200;
    let bar = ProgressBar::new(2 * (rays.len() as u64 + 3) + 20);
    bar.set_style(
        ProgressStyle::with_template("study view {bar:30} {pos}/{len} {elapsed}").unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut rows = Vec::new();
    let mut tradeoff = Vec::new();
    for (label, z) in [("on the CDP (3)", cdp), ("10 mm behind (D)", cdp - 10e-3)] {
        let eye = Eye::of_system(&sys, z);
        let truth = ray_sampled(&sys, &eye, &eia, &opts, truth_rays, true)?.luminance();
        bar.inc(1);
        let mut series = Vec::new();
        for &n in &rays {
            let t = Instant::now();
            let img = ray_sampled(&sys, &eye, &eia, &opts, n, true)?.luminance();
            let s = t.elapsed().as_secs_f64();
            let e = relative_l2(&img, &truth);
            rows.push(json!({"case": label, "accommodation_z_m": z, "method": "reference", "rays": n, "rel_error": e, "seconds": s}));
            series.push((s, e));
            bar.inc(1);
        }
        let mut fast_points = Vec::new();
        for (name, psf) in [("fast (wave kernel)", PsfModel::Wave), ("fast (geometric kernel)", PsfModel::Geometric)] {
            let o = ViewOptions { psf, ..opts.clone() };
            let s = median_seconds(1, 3, || Ok(retinal_image(&sys, &eye, &eia, &o).map(|_| ())?))?;
            let img = retinal_image(&sys, &eye, &eia, &o)?;
            let e = relative_l2(&img.luminance(), &truth);
            rows.push(
                json!({"case": label, "accommodation_z_m": z, "method": name, "rel_error": e, "seconds": s, "warnings": img.warnings()}),
            );
            fast_points.push((name, s, e));
            bar.inc(1);
        }
        tradeoff.push((label, series, fast_points));
    }
    let mut chart = LineChart::new(
        format!("Retinal image ({0} x {0}): error against a {truth_rays}-ray eye", opts.retina.n),
        "time per image (s)",
        "relative L2 error",
    )
    .log(true, true);
    for (label, series, fast) in &tradeoff {
        chart = chart.with(Series::line_points(format!("ray-sampled eye, 25-800 rays, {label}"), series.clone()));
        for (name, s, e) in fast {
            chart = chart.with(Series::points(format!("{name}, {label}"), vec![(*s, *e)]));
        }
    }
    let mut files = chart.save(&dir.join("view-error-vs-time"))?;
    // The failure regions: the view angle (field angle of the beams) and the pupil (clipping, defocused).
    let truth_at = |eye: &Eye, o: &ViewOptions| -> Result<ii_view::image::RetinalImage> { Ok(ray_sampled(&sys, eye, &eia, o, 800, true)?) };
    let mut angle_rows = Vec::new();
    for deg in [0.0f64, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0, 16.0] {
        let eye = Eye::of_system(&sys, cdp).at_angle(deg.to_radians());
        let fast = retinal_image(&sys, &eye, &eia, &opts)?;
        let e = relative_l2(&fast.luminance(), &truth_at(&eye, &opts)?.luminance());
        let d = &fast.diagnostics[1];
        angle_rows.push(json!({"view_angle_rad": deg.to_radians(), "rel_error": e, "off_axis_energy_fraction": d.off_axis_energy_fraction, "warned": !fast.warnings().is_empty(), "warnings": fast.warnings()}));
        bar.inc(1);
    }
    let mut pupil_rows = Vec::new();
    for (pupil, z) in [(4e-3, cdp - 10e-3), (2e-3, cdp - 10e-3), (1e-3, cdp - 10e-3), (1e-3, -0.1), (0.6e-3, -0.2), (1e-3, cdp)] {
        let s = sys.clone().with_pupil(pupil)?;
        let eye = Eye::of_system(&s, z);
        let fast = retinal_image(&s, &eye, &eia, &opts)?;
        let e = relative_l2(&fast.luminance(), &ray_sampled(&s, &eye, &eia, &opts, 800, true)?.luminance());
        let d = &fast.diagnostics[1];
        pupil_rows.push(json!({"pupil_diameter_m": pupil, "accommodation_z_m": z, "rel_error": e, "clipped_energy_fraction": d.clipped_energy_fraction, "clipped_centroid_error_rad": d.clipped_centroid_error_rad, "warned": !fast.warnings().is_empty(), "warnings": fast.warnings()}));
        bar.inc(1);
    }
    bar.finish_and_clear();
    let pts = |rows: &[Value], x: &str, scale: f64, warned: bool| -> Vec<(f64, f64)> {
        rows.iter()
            .filter(|r| r["warned"].as_bool() == Some(warned))
            .map(|r| (r[x].as_f64().unwrap_or(f64::NAN) * scale, r["rel_error"].as_f64().unwrap_or(f64::NAN)))
            .collect()
    };
    let angle_chart =
        LineChart::new("Fast method against the ray-sampled eye, in focus, by view angle", "view angle (deg)", "relative L2 error")
            .with(Series::points("no warning", pts(&angle_rows, "view_angle_rad", 180.0 / std::f64::consts::PI, false)))
            .with(Series::points("warned (field angle)", pts(&angle_rows, "view_angle_rad", 180.0 / std::f64::consts::PI, true)));
    files.extend(angle_chart.save(&dir.join("view-error-vs-angle"))?);
    let v = json!({
        "retina": {"samples": opts.retina.n, "pitch_rad": opts.retina.pitch}, "truth_rays": truth_rays,
        "rows": rows, "by_view_angle": angle_rows, "by_pupil": pupil_rows,
        "seconds": t_all.elapsed().as_secs_f64(), "files": files,
    });
    write_json(&dir.join("study-view.json"), &v)?;
    if a.json {
        print_json(&v)
    } else {
        for r in v["rows"].as_array().into_iter().flatten() {
            println!(
                "{:>18} {:>24} {:>5} rays: error {:.4}, {:.3} s",
                r["case"].as_str().unwrap_or(""),
                r["method"].as_str().unwrap_or(""),
                r["rays"].as_u64().map(|n| n.to_string()).unwrap_or_default(),
                r["rel_error"].as_f64().unwrap_or(f64::NAN),
                r["seconds"].as_f64().unwrap_or(f64::NAN)
            );
        }
        for r in v["by_view_angle"].as_array().into_iter().flatten() {
            println!(
                "view {:5.1} deg: error {:.4}, off-axis light {:.2}, warned {}",
                r["view_angle_rad"].as_f64().unwrap_or(f64::NAN).to_degrees(),
                r["rel_error"].as_f64().unwrap_or(f64::NAN),
                r["off_axis_energy_fraction"].as_f64().unwrap_or(f64::NAN),
                r["warned"]
            );
        }
        for r in v["by_pupil"].as_array().into_iter().flatten() {
            println!(
                "pupil {:.1} mm, accommodated at {:7.2} mm: error {:.4}, clipped light {:.2}, warned {}",
                r["pupil_diameter_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
                r["accommodation_z_m"].as_f64().unwrap_or(f64::NAN) * 1e3,
                r["rel_error"].as_f64().unwrap_or(f64::NAN),
                r["clipped_energy_fraction"].as_f64().unwrap_or(f64::NAN),
                r["warned"]
            );
        }
        println!("wrote {} files to {}", files.len() + 1, dir.display());
        Ok(())
    }
}

/// Arguments of `metaii resolution`.
#[derive(clap::Args, Debug)]
pub struct ResolutionArgs {
    /// Output directory.
    #[arg(long, default_value = "out/resolution")]
    pub out: PathBuf,
    /// System file (default: the paper's AR system, where the paper measured its resolution).
    #[arg(long)]
    pub system: Option<String>,
    /// Depth of the ring target (the paper: 355 mm from the array).
    #[arg(long, default_value = "-355mm", allow_hyphen_values = true)]
    pub ring_z: String,
    /// Ring width (the paper: 14.2 mm / 33 voxels).
    #[arg(long, default_value = "0.4303mm")]
    pub ring_width: String,
    /// Angular frequency of the through-focus grating, e.g. `3/deg` is written as cycles per degree.
    #[arg(long, default_value_t = 3.0)]
    pub cycles_per_degree: f64,
    /// Print one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
}

/// Run `metaii resolution`.
pub fn resolution(a: ResolutionArgs) -> Result<()> {
    let v = resolution_compute(&a)?;
    if a.json {
        print_json(&v)
    } else {
        print!("{}", resolution_text(&v));
        Ok(())
    }
}

/// Lines for people.
pub fn resolution_text(v: &Value) -> String {
    let r = &v["rings"];
    let f = |x: &Value| x.as_f64().unwrap_or(f64::NAN);
    let mut s = format!(
        "rings at {:.0} mm, {:.3} mm wide ({:.3} mrad): {} of 8 pairs resolved, {} voxels, {:.1} PPD (paper: 33 voxels, 14.4 PPD); finest fully resolved ring: {}\n",
        -f(&r["z_m"]) * 1e3,
        f(&r["ring_width_m"]) * 1e3,
        f(&r["ring_rad"]) * 1e3,
        r["resolved_pairs"],
        r["resolved_voxels"],
        f(&r["ppd"]),
        r["limit_ppd"].as_f64().map_or("none in the sweep".into(), |p| format!("{p:.1} PPD"))
    );
    for t in v["through_focus"]["layers"].as_array().into_iter().flatten() {
        s += &format!(
            "grating at {:.0} mm ({:.2} D): modulation peaks at {:.1} D ({:.3})\n",
            -f(&t["layer_z_m"]) * 1e3,
            f(&t["intended_vergence_per_m"]),
            f(&t["peak_vergence_per_m"]),
            f(&t["peak_modulation"])
        );
    }
    for e in v["eyebox"].as_array().into_iter().flatten() {
        s += &format!(
            "F/{:.1}: eyebox first order {:.3} mm, simulated {:.3} mm\n",
            f(&e["f_number"]),
            f(&e["eyebox_first_order_m"]) * 1e3,
            f(&e["eyebox_simulated_m"]) * 1e3
        );
    }
    s
}

/// The resolution study: JSON and files. Shared with the demo.
pub fn resolution_compute(a: &ResolutionArgs) -> Result<Value> {
    use ii_view::resolution::{MAX_CROSSTALK, RESOLVED_MODULATION, eyebox_scan, eyebox_width, rings, through_focus};
    use optics_core::units::Dimension;
    let t0 = Instant::now();
    let dir = out_dir(&a.out)?;
    let (sys, source) = load_system(a.system.as_deref(), "paper-ar")?;
    let ring_z = crate::inputs::quantity("--ring-z", &a.ring_z, Dimension::Length)?;
    let width = crate::inputs::quantity("--ring-width", &a.ring_width, Dimension::Length)?;
    if !(a.cycles_per_degree.is_finite() && a.cycles_per_degree > 0.0) {
        return Err(crate::bad_input("--cycles-per-degree: expected a frequency > 0"));
    }
    let opts = ViewOptions::default_for(&sys)?;
    let bar = ProgressBar::new(4);
    bar.set_style(
        ProgressStyle::with_template("resolution {bar:20} {pos}/{len} {elapsed}").unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    // The ring target at the paper's size, then ring widths from fine to coarse for the limit.
    let paper = rings(&sys, ring_z, width, 8, &opts).map_err(crate::bad_input)?;
    let mut sweep = Vec::new();
    for i in 0..=12 {
        let w = width * (0.5 + 0.125 * i as f64);
        let r = rings(&sys, ring_z, w, 8, &opts)?;
        sweep.push(json!({"ring_width_m": w, "ring_rad": r.ring_rad, "resolved_pairs": r.resolved_pairs, "modulation": r.modulation}));
    }
    let finest = sweep.iter().find(|r| r["resolved_pairs"].as_u64() == Some(8));
    let limit_ppd = finest.map(|r| 1.0 / r["ring_rad"].as_f64().unwrap_or(f64::NAN).to_degrees());
    bar.inc(1);
    let half = opts.retina.half_field().to_degrees();
    let mut heat = optics_core::plot::Heatmap::new(
        format!("Ring target at {:.0} mm, accommodated there: {} of 8 pairs resolved", -ring_z * 1e3, paper.resolved_pairs),
        paper.image.clone(),
        (-half, half),
        (-half, half),
    )
    .labels("camera angle x (deg)", "camera angle y (deg)", "retinal irradiance (white layer in focus = 1)");
    heat.origin = optics_core::plot::Origin::Upper;
    heat.colormap = optics_core::plot::Colormap::Gray;
    let mut files = heat.save(&dir.join("rings"))?;
    let mod_chart = LineChart::new("Ring modulation from the centre out", "ring pair (from the centre)", "Michelson modulation")
        .with(Series::line_points("paper's target", paper.modulation.iter().enumerate().map(|(k, &m)| ((k + 1) as f64, m)).collect()))
        .with(Series::dashed("resolved threshold", vec![(1.0, RESOLVED_MODULATION), (8.0, RESOLVED_MODULATION)]));
    files.extend(mod_chart.save(&dir.join("ring-modulation"))?);
    // Through focus: gratings at the paper's AR depths and at the central depth plane.
    let freq = a.cycles_per_degree * 180.0 / std::f64::consts::PI;
    let vergences: Vec<f64> = (0..=28).map(|i| 0.5 * i as f64).collect();
    let mut depths = vec![-80e-3, -300e-3];
    if let DepthPlane::Finite { z } = sys.central_depth_plane()
        && z < 0.0
    {
        depths.push(z);
    }
    let mut tf = Vec::new();
    let mut tf_chart = LineChart::new(
        format!("Through-focus modulation at {:.1} cycles/deg", a.cycles_per_degree),
        "accommodation (dioptres from the eye)",
        "retinal modulation / grating modulation",
    );
    for &z in &depths {
        let m = through_focus(&sys, z, freq, &vergences, &opts)?;
        let (ipk, _) = m.iter().enumerate().fold((0, f64::NEG_INFINITY), |b, (i, &v)| if v > b.1 { (i, v) } else { b });
        let intended = 1.0 / (sys.eye_relief - z);
        tf.push(json!({"layer_z_m": z, "intended_vergence_per_m": intended, "peak_vergence_per_m": vergences[ipk], "peak_modulation": m[ipk], "modulation": m}));
        tf_chart = tf_chart
            .with(Series::line(format!("layer at {:.0} mm ({:.2} D)", -z * 1e3, intended), vergences.iter().copied().zip(m).collect()));
    }
    files.extend(tf_chart.save(&dir.join("through-focus"))?);
    bar.inc(1);
    // Eyebox against F-number, the central depth plane held where the system has it.
    let DepthPlane::Finite { z: zc } = sys.central_depth_plane() else {
        return Err(crate::bad_input("--system: the eyebox study needs a finite central depth plane"));
    };
    let mut wide = opts.clone();
    wide.retina = Retina::spanning(128, 3.0 * sys.field_of_view().x_rad)?;
    let small = sys.clone().with_pupil(0.2e-3)?;
    let positions: Vec<f64> = (-50..=50).map(|i| i as f64 * 0.08e-3).collect();
    let mut eyebox = Vec::new();
    for fnum in [4.0, 6.0, 8.0, 12.6, 16.0, 20.0] {
        let f = fnum * sys.lens_pitch;
        let g = f * zc.abs() / (f + zc.abs());
        let mut s = small.clone();
        s.focal_length = f;
        let s = s.with_gap(g)?;
        let scan = eyebox_scan(&s, &positions, &wide)?;
        eyebox.push(json!({
            "f_number": fnum, "focal_length_m": f, "gap_m": g, "eyebox_first_order_m": s.eyebox(),
            "eyebox_simulated_m": eyebox_width(&positions, &scan, MAX_CROSSTALK),
        }));
    }
    bar.inc(1);
    let eb_chart = LineChart::new(
        format!("Eyebox against F-number (CDP held at {:.0} mm, eye at {:.0} mm)", -zc * 1e3, sys.eye_relief * 1e3),
        "F-number f / p",
        "eyebox (mm)",
    )
    .with(Series::line(
        "first order, p d / g - (M - 1) p",
        eyebox.iter().map(|e| (e["f_number"].as_f64().unwrap_or(0.0), e["eyebox_first_order_m"].as_f64().unwrap_or(0.0) * 1e3)).collect(),
    ))
    .with(Series::points(
        format!("simulated: under {:.0} % lost or crossed (0.2 mm pupil)", MAX_CROSSTALK * 100.0),
        eyebox.iter().map(|e| (e["f_number"].as_f64().unwrap_or(0.0), e["eyebox_simulated_m"].as_f64().unwrap_or(0.0) * 1e3)).collect(),
    ));
    files.extend(eb_chart.save(&dir.join("eyebox-vs-fnumber"))?);
    bar.finish_and_clear();
    let v = json!({
        "system": source,
        "rings": {
            "z_m": ring_z, "ring_width_m": width, "ring_rad": paper.ring_rad, "modulation": paper.modulation,
            "resolved_pairs": paper.resolved_pairs, "resolved_voxels": paper.resolved_voxels, "ppd": paper.ppd,
            "threshold_modulation": RESOLVED_MODULATION, "sweep": sweep, "limit_ppd": limit_ppd,
            "paper": {"resolved_voxels": 33, "ppd": 14.4},
        },
        "through_focus": {"cycles_per_degree": a.cycles_per_degree, "vergences_per_m": vergences, "layers": tf},
        "eyebox": eyebox,
        "system_prediction": {"pixels_per_degree": sys.angular_resolution().pixels_per_degree, "eyebox_m": sys.eyebox()},
        "seconds": t0.elapsed().as_secs_f64(), "files": files,
    });
    let path = dir.join("resolution.json");
    let mut v = v;
    v["files"].as_array_mut().expect("files").push(json!(path));
    write_json(&path, &v)?;
    Ok(v)
}
