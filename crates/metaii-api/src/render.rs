//! `metaii render`: the elemental image array of a scene (and of a sequence of scenes).
