//! A minimal RGB raster with the few drawing primitives the pictures need, and PNG encoding.

use super::font;

#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error("PNG encoding failed: {0}")]
    Encode(#[from] png::EncodingError),
}

/// An 8-bit sRGB image, row-major, 3 bytes a pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbImage {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl RgbImage {
    pub fn new(width: u32, height: u32, fill: [u8; 3]) -> Self {
        let mut data = Vec::with_capacity((width * height * 3) as usize);
        for _ in 0..width * height {
            data.extend_from_slice(&fill);
        }
        RgbImage {
            width,
            height,
            data,
        }
    }

    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = ((y * self.width + x) * 3) as usize;
        [self.data[i], self.data[i + 1], self.data[i + 2]]
    }

    /// Sets a pixel; coordinates outside the image are ignored, so shapes clip for free.
    pub fn put(&mut self, x: i64, y: i64, c: [u8; 3]) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = ((y as u32 * self.width + x as u32) * 3) as usize;
            self.data[i..i + 3].copy_from_slice(&c);
        }
    }

    pub fn fill_rect(&mut self, x: i64, y: i64, w: i64, h: i64, c: [u8; 3]) {
        let (x0, y0) = (x.max(0), y.max(0));
        let x1 = (x + w).min(self.width as i64);
        let y1 = (y + h).min(self.height as i64);
        for yy in y0..y1 {
            for xx in x0..x1 {
                self.put(xx, yy, c);
            }
        }
    }

    pub fn stroke_rect(&mut self, x: i64, y: i64, w: i64, h: i64, c: [u8; 3]) {
        if w <= 0 || h <= 0 {
            return;
        }
        self.fill_rect(x, y, w, 1, c);
        self.fill_rect(x, y + h - 1, w, 1, c);
        self.fill_rect(x, y, 1, h, c);
        self.fill_rect(x + w - 1, y, 1, h, c);
    }

    pub fn fill_disc(&mut self, cx: i64, cy: i64, r: i64, c: [u8; 3]) {
        for dy in -r..=r {
            for dx in -r..=r {
                if dx * dx + dy * dy <= r * r {
                    self.put(cx + dx, cy + dy, c);
                }
            }
        }
    }

    /// A filled triangle pointing up, with its apex at `(cx, top)`.
    pub fn fill_triangle_up(&mut self, cx: i64, top: i64, half: i64, c: [u8; 3]) {
        for dy in 0..=half {
            self.fill_rect(cx - dy, top + dy, 2 * dy + 1, 1, c);
        }
    }

    /// Text in the built-in 5×7 font; `scale` ≥ 1 multiplies the glyph size.
    pub fn draw_text(&mut self, x: i64, y: i64, text: &str, scale: u32, c: [u8; 3]) {
        for (dx, dy) in font::pixels(text, scale) {
            self.put(x + dx as i64, y + dy as i64, c);
        }
    }

    /// Text on a solid backing box, so labels stay legible on any background.
    pub fn draw_label(&mut self, x: i64, y: i64, text: &str, scale: u32, fg: [u8; 3], bg: [u8; 3]) {
        let (w, h, m) = (
            font::text_width(text, scale) as i64,
            (font::HEIGHT * scale) as i64,
            scale as i64,
        );
        self.fill_rect(x - m, y - m, w + 2 * m, h + 2 * m, bg);
        self.draw_text(x, y, text, scale, fg);
    }

    pub fn encode_png(&self) -> Result<Vec<u8>, ImageError> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut writer = enc.write_header()?;
            writer.write_image_data(&self.data)?;
            writer.finish()?;
        }
        Ok(out)
    }
}

/// Black or white, whichever reads better on `bg`.
pub fn contrast(bg: [u8; 3]) -> [u8; 3] {
    let l = 0.299 * bg[0] as f32 + 0.587 * bg[1] as f32 + 0.114 * bg[2] as f32;
    if l > 140.0 {
        [0, 0, 0]
    } else {
        [255, 255, 255]
    }
}

/// Scales a colour's brightness.
pub fn shade(c: [u8; 3], k: f32) -> [u8; 3] {
    std::array::from_fn(|i| (c[i] as f32 * k).round().clamp(0.0, 255.0) as u8)
}
