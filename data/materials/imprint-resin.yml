# metaii's assumed dispersion for the paper's high-index imprint resin (not a measurement).
# No published dispersion of the paper's resin was found; the paper gives n = 1.9 at 547 nm. This is a
# two-term Cauchy formula (refractiveindex.info's formula 5, n = C1 + C2 lambda^C3) through n = 1.9 at
# 0.547 um, with the Abbe number V_d = 30 typical of inorganic-nanoparticle-loaded high-index imprint resins:
#   n_F - n_C = C2 (0.4861^-2 - 0.6563^-2) = 1.910 C2 = (n_d - 1) / 30  ->  C2 = 0.01571 um^2,
#   C1 = 1.9 - C2 / 0.547^2 = 1.84749 (V_d is then 29.8).
# Replace it with a measured file (refractiveindex.info YAML) when one is available (docs/fab.md).
REFERENCES: |
    metaii's assumption (docs/fab.md): Cauchy through n = 1.9 at 547 nm (the paper), Abbe number 30.
COMMENTS: |
    High-index nanoimprint resin, assumed dispersion.
DATA:
  - type: formula 5
    wavelength_range: 0.38 1.0
    coefficients: 1.84749 0.01571 -2
