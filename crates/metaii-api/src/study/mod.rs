//! Accuracy-against-time studies: each fast method against its reference, with the charts in docs/.

pub mod propagation;
pub mod rcwa;
pub mod render;
pub mod view;
