//! `metaii focus-cue`: the paper's focus-cue and motion-parallax experiment.
