//! The paper's metalens and its focus cue through the library: the focal length from Fig. 2's simulation, and
//! for the eye accommodated on each glyph, how much sharper that glyph looks than the other one.
//!
//! `cargo run --release -p metaii-api --example paper`
use metaii_api::{Context, fig2, focus_cue};

/// Run fig2 and the focus cue; print the focal length and the two sharpness ratios.
pub fn main() -> Result<(), metaii_api::Error> {
    let ctx = Context::new();
    let lens = fig2::run(&fig2::Request::default(), &ctx)?;
    println!("focal length {:.4} mm (paper: 5.8 mm)", lens.focal_length_m * 1e3);
    let cue = focus_cue::run(&focus_cue::Request::default(), &ctx)?;
    // Cases run accommodation-major, near glyph first: the i-th straight-ahead case is focused on glyph i.
    for (i, case) in cue.cases.iter().filter(|c| c.view_angle_rad == 0.0).enumerate() {
        let (on, off) = (&case.glyphs[i], &case.glyphs[1 - i]);
        println!(
            "accommodated on \"{}\" ({:.2} mm): sharpness ratio {:.2} against \"{}\"",
            on.name,
            case.accommodation_z_m * 1e3,
            on.sharpness / off.sharpness,
            off.name
        );
    }
    Ok(())
}
