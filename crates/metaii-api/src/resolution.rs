//! `metaii resolution`: resolution as the eye sees it.
