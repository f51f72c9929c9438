//! `metaii rcwa`: one nanopillar cell by RCWA.
