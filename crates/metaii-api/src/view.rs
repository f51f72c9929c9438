//! `metaii view`: the retinal image of a scene shown on the display.
