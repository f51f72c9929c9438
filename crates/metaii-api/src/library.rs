//! `metaii library`: the nanopillar phase/amplitude library.
