//! A real view tile: one of the 36 discretised views rendered from a viewpoint's skybox
//! the way the Matterport3D simulator renders it (a pinhole camera of [`VIEW_VFOV_DEG`] at
//! the view's heading and elevation, no roll), so REVERIE's boxes and the candidate
//! markers, placed in 640×480 view coordinates, fall on what they name.

use super::image::RgbImage;
use crate::world::skybox::CubeMap;
use crate::world::{VIEW_HEIGHT, VIEW_VFOV_DEG, VIEW_WIDTH, view_direction};

/// Samples per tile pixel along each axis: a 128-pixel tile covers about 1.4 skybox
/// texels of a 512-pixel face per pixel, so 2×2 keeps edges from crawling.
const SUPERSAMPLE: u32 = 2;

/// The camera of one view: where it looks, its right and up, and its focal length in
/// view pixels (square pixels, as the simulator's `glm::perspective`).
struct Camera {
    forward: [f64; 3],
    right: [f64; 3],
    up: [f64; 3],
    focal: f64,
}

impl Camera {
    fn of(view: u8) -> Camera {
        let (h, e) = view_direction(view);
        let (sh, ch, se, ce) = (h.sin(), h.cos(), e.sin(), e.cos());
        Camera {
            forward: [sh * ce, ch * ce, se],
            // Heading grows clockwise, so the camera's right is +90° of heading, level.
            right: [ch, -sh, 0.0],
            up: [-sh * se, -ch * se, ce],
            focal: (VIEW_HEIGHT as f64 / 2.0) / (VIEW_VFOV_DEG.to_radians() / 2.0).tan(),
        }
    }

    fn ray(&self, px: f64, py: f64) -> [f64; 3] {
        let (x, y) = (px - VIEW_WIDTH as f64 / 2.0, VIEW_HEIGHT as f64 / 2.0 - py);
        std::array::from_fn(|k| self.focal * self.forward[k] + x * self.right[k] + y * self.up[k])
    }
}

/// The world direction through point (`px`, `py`) of view `view`'s 640×480 image.
pub fn view_ray(view: u8, px: f64, py: f64) -> [f64; 3] {
    Camera::of(view).ray(px, py)
}

/// Paints view `view` of `cube` into the `tw`×`th` tile of `img` at (`x0`, `y0`).
pub fn draw_view(img: &mut RgbImage, x0: i64, y0: i64, tw: i64, th: i64, view: u8, cube: &CubeMap) {
    let camera = Camera::of(view);
    let (sx, sy) = (
        VIEW_WIDTH as f64 / tw as f64,
        VIEW_HEIGHT as f64 / th as f64,
    );
    let n = SUPERSAMPLE as f64;
    let count = (SUPERSAMPLE * SUPERSAMPLE) as f32;
    for y in 0..th {
        for x in 0..tw {
            let mut sum = [0f32; 3];
            for j in 0..SUPERSAMPLE {
                for i in 0..SUPERSAMPLE {
                    let px = (x as f64 + (i as f64 + 0.5) / n) * sx;
                    let py = (y as f64 + (j as f64 + 0.5) / n) * sy;
                    let c = cube.sample(camera.ray(px, py));
                    for k in 0..3 {
                        sum[k] += c[k];
                    }
                }
            }
            img.put(
                x0 + x,
                y0 + y,
                sum.map(|v| (v / count).round().clamp(0.0, 255.0) as u8),
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The centre of a view looks along its own heading and elevation; its right edge is
    /// half the horizontal field of view to the right.
    #[test]
    fn view_rays_follow_the_views_headings() {
        for view in [12u8, 15, 27, 2] {
            let (h, e) = view_direction(view);
            let r = view_ray(view, 320.0, 240.0);
            let len = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
            assert!((r[0].atan2(r[1]) - crate::world::wrap_angle(h)).abs() < 1e-9);
            assert!(((r[2] / len).asin() - e).abs() < 1e-9);
        }
        let edge = view_ray(12, 640.0, 240.0);
        let half_hfov = ((4.0 / 3.0) * (VIEW_VFOV_DEG.to_radians() / 2.0).tan()).atan();
        assert!((edge[0].atan2(edge[1]) - half_hfov).abs() < 1e-9);
        let top = view_ray(12, 320.0, 0.0);
        assert!(top[2] > 0.0, "row 0 is the top of the picture");
    }
}
