//! A REVERIE scan written by the tests, with skybox images made for it in either layout:
//! each cube face one flat colour and two patches at known world directions, so a test can
//! say which pixels a correct panorama shows where.

use std::path::{Path, PathBuf};

use serde_json::{Value, json};

/// Flat colours of the six faces, in the strip's order (0 up … 5 down on a real pose).
pub const FACE_RGB: [[u8; 3]; 6] = [
    [220, 40, 40],
    [40, 200, 60],
    [40, 60, 220],
    [230, 210, 40],
    [240, 140, 30],
    [150, 50, 200],
];
/// Painted around heading 90° level: where the candidate from `a` to `b` points.
pub const TOWARD_B: [u8; 3] = [255, 0, 255];
/// Painted around the centre of the lamp's box in view 13 of `a` ([`LAMP_BOX`]).
pub const LAMP_RGB: [u8; 3] = [0, 230, 230];
/// The lamp's `bbox2d` in view 13 (heading 30°, level) of viewpoint `a`.
pub const LAMP_BOX: [f32; 4] = [400.0, 140.0, 160.0, 200.0];
/// Patch radius, degrees.
pub const PATCH_DEG: f64 = 14.0;
/// Pixels per face side.
pub const FACE: u32 = 64;

/// How the fixture's viewpoints are turned: a real pose's form (the skybox's +Y up, as
/// every Matterport pose has it), yawed 20° so a test that ignored the pose would fail.
pub fn rotation() -> [[f64; 3]; 3] {
    let (s, c) = 20f64.to_radians().sin_cos();
    [[-c, 0.0, s], [-s, 0.0, -c], [0.0, -1.0, 0.0]]
}

fn pose(x: f64, y: f64, z: f64) -> Vec<f64> {
    let r = rotation();
    vec![
        r[0][0], r[0][1], r[0][2], x, r[1][0], r[1][1], r[1][2], y, r[2][0], r[2][1], r[2][2], z,
        0.0, 0.0, 0.0, 1.0,
    ]
}

/// Viewpoints of scan `fix`: `b` due east of `a` (heading 90°), `c` north of `b`.
pub const VIEWPOINTS: [(&str, [f64; 3]); 3] = [
    ("a", [0.0, 0.0, 1.5]),
    ("b", [2.0, 0.0, 1.5]),
    ("c", [2.0, 2.0, 1.5]),
];

/// Writes REVERIE's files for scan `fix` into `dir` (connectivity/, BBox/ and
/// `REVERIE_val_unseen.json`): one episode a → b → c, heading 0, the lamp seen from `a`.
pub fn write_reverie(dir: &Path) {
    let n = VIEWPOINTS.len();
    let entries: Vec<Value> = VIEWPOINTS
        .iter()
        .enumerate()
        .map(|(i, (id, p))| {
            let unob: Vec<bool> = (0..n).map(|j| i.abs_diff(j) == 1).collect();
            json!({"image_id": id, "pose": pose(p[0], p[1], p[2]), "included": true,
                   "visible": unob, "unobstructed": unob, "height": 1.5})
        })
        .collect();
    let conn = dir.join("connectivity");
    std::fs::create_dir_all(&conn).unwrap();
    std::fs::write(
        conn.join("fix_connectivity.json"),
        Value::from(entries).to_string(),
    )
    .unwrap();
    let episodes = json!([
        {"id": "7_31", "scan": "fix", "path_id": 7, "path": ["a", "b", "c"], "heading": 0.0,
         "objId": 31, "instructions": ["Walk east, turn left and touch the lamp."]}
    ]);
    std::fs::write(dir.join("REVERIE_val_unseen.json"), episodes.to_string()).unwrap();
    let bbox = dir.join("BBox");
    std::fs::create_dir_all(&bbox).unwrap();
    let boxes = json!({"a": {"31": {"name": "lamp", "visible_pos": [13], "bbox2d": [LAMP_BOX]}}});
    std::fs::write(bbox.join("fix_a.json"), boxes.to_string()).unwrap();
    for vp in ["b", "c"] {
        let b = json!({vp: {"31": {"name": "lamp", "visible_pos": [12], "bbox2d": [[300, 200, 40, 40]]}}});
        std::fs::write(bbox.join(format!("fix_{vp}.json")), b.to_string()).unwrap();
    }
}

/// The two skybox layouts the simulator's data comes in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// `VP_skybox_small.jpg`: six faces side by side.
    Strip,
    /// `VP_skybox0_sami.jpg` … `VP_skybox5_sami.jpg`.
    Faces,
}

/// The cube-map direction at texture point (`s`, `t`) of strip face `face`: OpenGL's
/// cube-map table read backwards (written here apart from the program's own, so the two
/// check each other).
fn texel_direction(face: usize, s: f64, t: f64) -> [f64; 3] {
    let (sc, tc) = (2.0 * s - 1.0, 2.0 * t - 1.0);
    match face {
        0 => [sc, 1.0, tc],
        1 => [sc, -tc, 1.0],
        2 => [1.0, -tc, -sc],
        3 => [-sc, -tc, -1.0],
        4 => [-1.0, -tc, sc],
        _ => [sc, -1.0, -tc],
    }
}

/// World direction of heading/elevation in degrees (heading from +y, clockwise).
pub fn direction(heading_deg: f64, elevation_deg: f64) -> [f64; 3] {
    let (h, e) = (heading_deg.to_radians(), elevation_deg.to_radians());
    [h.sin() * e.cos(), h.cos() * e.cos(), e.sin()]
}

fn angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    let dot: f64 = (0..3).map(|k| a[k] * b[k]).sum();
    let n = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    (dot / (n(a) * n(b))).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Face `face` of the fixture skybox: its flat colour, and the patches where their world
/// directions fall on it (the world direction of cube direction `v` is `−R v`).
pub fn face_image(face: usize, lamp: [f64; 3]) -> image::RgbImage {
    let r = rotation();
    let toward_b = direction(90.0, 0.0);
    image::RgbImage::from_fn(FACE, FACE, |x, y| {
        let v = texel_direction(
            face,
            (x as f64 + 0.5) / FACE as f64,
            (y as f64 + 0.5) / FACE as f64,
        );
        let w: [f64; 3] = std::array::from_fn(|i| -(0..3).map(|j| r[i][j] * v[j]).sum::<f64>());
        let rgb = if angle_deg(w, toward_b) < PATCH_DEG {
            TOWARD_B
        } else if angle_deg(w, lamp) < PATCH_DEG {
            LAMP_RGB
        } else {
            FACE_RGB[face]
        };
        image::Rgb(rgb)
    })
}

fn jpeg(img: &image::RgbImage, path: &Path) {
    let mut out = std::io::Cursor::new(Vec::new());
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 95)
        .encode_image(img)
        .unwrap();
    std::fs::write(path, out.into_inner()).unwrap();
}

/// Writes viewpoint `vp`'s skybox under `scans` (a `v1/scans` folder) in `layout`; `lamp`
/// is the world direction of the lamp patch. Returns the folder written into.
pub fn write_skybox(scans: &Path, vp: &str, layout: Layout, lamp: [f64; 3]) -> PathBuf {
    let dir = scans.join("fix").join("matterport_skybox_images");
    std::fs::create_dir_all(&dir).unwrap();
    let faces: Vec<image::RgbImage> = (0..6).map(|f| face_image(f, lamp)).collect();
    match layout {
        Layout::Strip => {
            let mut strip = image::RgbImage::new(6 * FACE, FACE);
            for (f, face) in faces.iter().enumerate() {
                image::imageops::replace(&mut strip, face, (f as u32 * FACE) as i64, 0);
            }
            jpeg(&strip, &dir.join(format!("{vp}_skybox_small.jpg")));
        }
        Layout::Faces => {
            for (f, face) in faces.iter().enumerate() {
                jpeg(face, &dir.join(format!("{vp}_skybox{f}_sami.jpg")));
            }
        }
    }
    dir
}

/// Whether two colours are within `tol` per channel (JPEG moves them a little).
pub fn near(a: [u8; 3], b: [u8; 3], tol: u8) -> bool {
    (0..3).all(|k| a[k].abs_diff(b[k]) <= tol)
}
