"""Fig. 2h (the metalens MTF) and the focus-cue numbers of the paper, from Python.

    python examples/fig2_and_focus_cue.py [OUT_DIR]     # writes OUT_DIR/fig2h_mtf.png (default: .)
"""
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

import metaii

out = Path(sys.argv[1] if len(sys.argv) > 1 else ".")
lens = metaii.fig2("paper-real", wavelengths=["547nm"])  # one metalens of the array, wave optics
print(f"focal length {lens.focal_length_m * 1e3:.3f} mm (paper: 5.8 mm), FWHM {lens.fwhm_airy_m * 1e6:.2f} um (paper: 6.6 um)")
f = lens.mtf_freq_per_m / 1e3  # cycles/mm
plt.plot(f, lens.mtf_x, label="simulated")
plt.plot(f, lens.mtf_limit_square, "--", label="diffraction limit, square aperture")
plt.plot(f, lens.mtf_limit_diagonal, ":", label="circle of the diagonal (paper's convention)")
plt.xlabel("spatial frequency (cycles/mm)"), plt.ylabel("MTF"), plt.ylim(0, 1.02), plt.legend()
plt.title(f"Fig. 2h: MTF along x at the focal plane, {lens.wavelength_m * 1e9:.0f} nm")
plt.savefig(out / "fig2h_mtf.png", dpi=120)

cue = metaii.focus_cue("real")  # the "3" on the central depth plane, the "D" 10 mm behind it
for case in cue.cases:
    sharp = ", ".join(f"{g['name']} {g['sharpness']:.3f}" for g in case["glyphs"])
    print(f"eye at {case['accommodation_z_m'] * 1e3:+.2f} mm, view {case['view_angle_rad']:+.3f} rad: sharpness {sharp}")
print(f"parallax: predicted {cue.parallax_predicted_rad * 1e3:.3f} mrad, simulated {cue.parallax_simulated_rad * 1e3:.3f} mrad")
