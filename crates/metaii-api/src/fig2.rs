//! `metaii fig2`: the metalens array simulated end to end (the paper's Fig. 2e-h).
