//! A picture in terminal cells: each cell is two pixels, the upper half block `▀` in the
//! top pixel's colour over the bottom pixel's as background.

use ratatui::buffer::Buffer;
use ratatui::layout::Rect;
use ratatui::style::Color;
use ratatui::widgets::Widget;

use crate::render::RgbImage;

/// The nearest colour of the xterm 256-colour palette (its 6×6×6 cube or its grey ramp).
pub fn to_256(c: [u8; 3]) -> u8 {
    let level = |v: u8| -> u8 {
        // Cube levels 0, 95, 135, 175, 215, 255.
        if v < 48 {
            0
        } else if v < 115 {
            1
        } else {
            (v - 35) / 40
        }
    };
    let (r, g, b) = (level(c[0]), level(c[1]), level(c[2]));
    let cube_value = |l: u8| if l == 0 { 0 } else { 55 + 40 * l as i32 };
    let cube = [cube_value(r), cube_value(g), cube_value(b)];
    let mean = (c[0] as i32 + c[1] as i32 + c[2] as i32) / 3;
    let grey_index = ((mean - 8).max(0) / 10).min(23);
    let grey = 8 + 10 * grey_index;
    let dist = |a: [i32; 3]| (0..3).map(|i| (a[i] - c[i] as i32).pow(2)).sum::<i32>();
    if dist([grey; 3]) < dist(cube) {
        232 + grey_index as u8
    } else {
        16 + 36 * r + 6 * g + b
    }
}

/// `c` as the terminal draws it: itself with 24-bit colour, else the palette's nearest.
pub fn terminal_colour(c: [u8; 3], truecolor: bool) -> Color {
    match truecolor {
        true => Color::Rgb(c[0], c[1], c[2]),
        false => Color::Indexed(to_256(c)),
    }
}

pub struct HalfBlocks<'a> {
    pub image: &'a RgbImage,
    pub truecolor: bool,
    /// Source columns `[x0, x1)` to draw (default: the whole width).
    pub crop: Option<(u32, u32)>,
}

impl HalfBlocks<'_> {
    /// Mean colour of the source pixels under output pixel (x, y) of a w×h picture.
    fn sample(&self, x: u32, y: u32, w: u32, h: u32) -> [u8; 3] {
        let img = self.image;
        let (cx0, cx1) = self.crop.unwrap_or((0, img.width));
        let span = cx1.saturating_sub(cx0).max(1);
        let x0 = cx0 + x * span / w;
        let x1 = (cx0 + (x + 1) * span / w).max(x0 + 1).min(img.width);
        let y0 = y * img.height / h;
        let y1 = ((y + 1) * img.height / h).max(y0 + 1).min(img.height);
        let mut sum = [0u32; 3];
        for yy in y0..y1 {
            for xx in x0..x1 {
                let p = img.pixel(xx, yy);
                for k in 0..3 {
                    sum[k] += p[k] as u32;
                }
            }
        }
        let n = ((x1 - x0) * (y1 - y0)).max(1);
        [(sum[0] / n) as u8, (sum[1] / n) as u8, (sum[2] / n) as u8]
    }

    fn colour(&self, c: [u8; 3]) -> Color {
        terminal_colour(c, self.truecolor)
    }
}

impl Widget for HalfBlocks<'_> {
    fn render(self, area: Rect, buf: &mut Buffer) {
        if area.width == 0 || area.height == 0 || self.image.width == 0 {
            return;
        }
        let (w, h) = (area.width as u32, area.height as u32 * 2);
        for cy in 0..area.height {
            for cx in 0..area.width {
                let top = self.sample(cx as u32, cy as u32 * 2, w, h);
                let bottom = self.sample(cx as u32, cy as u32 * 2 + 1, w, h);
                if let Some(cell) = buf.cell_mut((area.x + cx, area.y + cy)) {
                    cell.set_symbol("▀")
                        .set_fg(self.colour(top))
                        .set_bg(self.colour(bottom));
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn palette_maps_primaries_greys_and_the_cube() {
        assert_eq!(to_256([0, 0, 0]), 16);
        assert_eq!(to_256([255, 255, 255]), 231);
        assert_eq!(to_256([255, 0, 0]), 196);
        assert_eq!(to_256([128, 128, 128]), 244);
        assert_eq!(to_256([95, 135, 175]), 16 + 36 + 2 * 6 + 3);
    }
}
