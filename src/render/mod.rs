//! Pictures shared by every front end: the panorama image and the top-down map geometry.
//! Pure data plus a PNG encoder; the terminal, the web page and Rerun all draw from here.

pub mod backdrop;
pub mod describe;
pub mod font;
pub mod image;
pub mod panorama;
pub mod topdown;

pub use image::RgbImage;
pub use panorama::{PanoramaOptions, render_panorama};
pub use topdown::{FloorMap, TopDown};
