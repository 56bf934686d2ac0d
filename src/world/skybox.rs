//! Real panoramas: the Matterport3D skybox of each viewpoint, read from the user's own
//! `v1/scans` folder (`|images=DIR`), decoded when a picture first needs it and kept for a
//! few viewpoints. Nothing here is shipped or downloaded, and nothing the policy sees comes
//! from here: the pictures are for the person judging the agent.
//!
//! Files, per viewpoint `VP` of scan `SCAN`, under `DIR/SCAN/matterport_skybox_images/`:
//! - `VP_skybox_small.jpg`, the six faces side by side (what the Matterport3D simulator
//!   reads; its `scripts/downsize_skybox.py` concatenates `VP_skybox0_sami.jpg` …
//!   `VP_skybox5_sami.jpg` in that order), read first;
//! - else the six `VP_skyboxN_sami.jpg`, face N each.
//!
//! Which face is which, and how it is turned, is the simulator's
//! (peteanderson80/Matterport3DSimulator, `src/lib/NavGraph.cpp`, `loadCubemapImages`):
//! strip face 0 is the GL cube map's +Y, 1 is +Z, 2 is +X, 3 is −Z, 4 is −X, 5 is −Y, each
//! uploaded with the JPEG's top row first. `src/lib/MatterSim.cpp` (`renderScene`) draws the
//! cube turned by the viewpoint's pose rotation `R` (the connectivity file's 3×3 part) and
//! looks at it with `RotateX(−π/2 + elevation) · RotateZ(π + heading)`; working that through,
//! the world direction `w` (heading from +y clockwise, elevation up) shows the cube-map
//! texel in direction `v = −Rᵀ w`, chosen by the OpenGL cube-map rule ([`face_and_texel`]).
//! On real poses (`R`'s last row ≈ (0, −1, 0)) face 0 is the ceiling, 5 the floor, and 1–4 the
//! walls turning right. A view rendered by sampling this way is the simulator's view, so
//! REVERIE's `bbox2d` boxes (drawn in the simulator's 640×480 views) line up with it.

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use super::{Scene, Vp};

/// A viewpoint's pose rotation, row-major (how its skybox is turned in the world).
pub type Rotation = [[f64; 3]; 3];

/// Viewpoints whose decoded skyboxes are kept: a person looks at one episode's few
/// viewpoints at a time, and one 512-pixel skybox is 4.5 MB decoded.
const KEPT: usize = 8;

#[derive(Debug, thiserror::Error)]
pub enum SkyboxError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: not a readable JPEG: {reason}", path.display())]
    Decode { path: PathBuf, reason: String },
    #[error("{}: {reason}", path.display())]
    Shape { path: PathBuf, reason: String },
}

/// One face of a skybox: 8-bit RGB, row 0 the JPEG's top row.
#[derive(Clone, PartialEq, Eq)]
pub struct Face {
    pub width: u32,
    pub height: u32,
    pub data: Vec<u8>,
}

impl std::fmt::Debug for Face {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Face({}x{})", self.width, self.height)
    }
}

impl Face {
    fn texel(&self, x: i64, y: i64) -> [f32; 3] {
        let x = x.clamp(0, self.width as i64 - 1) as usize;
        let y = y.clamp(0, self.height as i64 - 1) as usize;
        let i = (y * self.width as usize + x) * 3;
        [
            self.data[i] as f32,
            self.data[i + 1] as f32,
            self.data[i + 2] as f32,
        ]
    }

    /// Bilinear at texture coordinates `s`, `t` in [0, 1], clamped to the edge (as the
    /// simulator's `GL_LINEAR`, `GL_CLAMP_TO_EDGE`).
    fn sample(&self, s: f64, t: f64) -> [f32; 3] {
        let u = s * self.width as f64 - 0.5;
        let v = t * self.height as f64 - 0.5;
        let (x0, y0) = (u.floor(), v.floor());
        let (fx, fy) = ((u - x0) as f32, (v - y0) as f32);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let [a, b, c, d] = [
            self.texel(x0, y0),
            self.texel(x0 + 1, y0),
            self.texel(x0, y0 + 1),
            self.texel(x0 + 1, y0 + 1),
        ];
        std::array::from_fn(|k| {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bottom = c[k] + (d[k] - c[k]) * fx;
            top + (bottom - top) * fy
        })
    }
}

/// A viewpoint's skybox: six faces in the strip's order and the pose that turns them.
#[derive(Debug, Clone, PartialEq)]
pub struct CubeMap {
    pub rotation: Rotation,
    pub faces: [Face; 6],
}

/// The face (strip index 0–5) and texture coordinates `s` (left to right), `t` (top to
/// bottom) of cube-map direction `v`: OpenGL's cube-map rule (the major axis picks the
/// face; table "Selection of cube map images" of the GL specification).
pub fn face_and_texel(v: [f64; 3]) -> (usize, f64, f64) {
    let [x, y, z] = v;
    let (ax, ay, az) = (x.abs(), y.abs(), z.abs());
    // (strip face, sc, tc, major axis magnitude)
    let (face, sc, tc, ma) = if ax >= ay && ax >= az {
        if x > 0.0 {
            (2, -z, -y, ax)
        } else {
            (4, z, -y, ax)
        }
    } else if ay >= az {
        if y > 0.0 {
            (0, x, z, ay)
        } else {
            (5, x, -z, ay)
        }
    } else if z > 0.0 {
        (1, x, -y, az)
    } else {
        (3, -x, -y, az)
    };
    let ma = ma.max(f64::MIN_POSITIVE);
    (face, (sc / ma + 1.0) / 2.0, (tc / ma + 1.0) / 2.0)
}

impl CubeMap {
    /// The cube-map direction showing world direction `w`: `−Rᵀ w` (see the module doc).
    pub fn cube_direction(&self, w: [f64; 3]) -> [f64; 3] {
        let r = &self.rotation;
        std::array::from_fn(|j| -(r[0][j] * w[0] + r[1][j] * w[1] + r[2][j] * w[2]))
    }

    /// The colour the simulator's camera records looking along world direction `w`
    /// (any length).
    pub fn sample(&self, w: [f64; 3]) -> [f32; 3] {
        let (face, s, t) = face_and_texel(self.cube_direction(w));
        self.faces[face].sample(s, t)
    }
}

/// The six faces of `strip` (six side by side, the simulator's cut: `cols / 6` wide each).
fn split_strip(path: &Path, strip: &image::RgbImage) -> Result<[Face; 6], SkyboxError> {
    let (w, h) = (strip.width() / 6, strip.height());
    if w == 0 || h == 0 {
        return Err(SkyboxError::Shape {
            path: path.to_path_buf(),
            reason: format!(
                "{}x{} px cannot hold six faces side by side",
                strip.width(),
                strip.height()
            ),
        });
    }
    Ok(std::array::from_fn(|f| {
        let mut data = Vec::with_capacity((w * h * 3) as usize);
        for y in 0..h {
            let row = (y * strip.width() + f as u32 * w) as usize * 3;
            data.extend_from_slice(&strip.as_raw()[row..row + (w * 3) as usize]);
        }
        Face {
            width: w,
            height: h,
            data,
        }
    }))
}

fn decode(path: &Path) -> Result<image::RgbImage, SkyboxError> {
    let bytes = std::fs::read(path).map_err(|source| SkyboxError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    image::load_from_memory_with_format(&bytes, image::ImageFormat::Jpeg)
        .map(|i| i.to_rgb8())
        .map_err(|e| SkyboxError::Decode {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })
}

/// The folder holding a scan's skybox images.
pub fn skybox_dir(scans: &Path, scan: &str) -> PathBuf {
    scans.join(scan).join("matterport_skybox_images")
}

/// The strip of viewpoint `vp` (read first) and its six separate faces.
pub fn strip_path(scans: &Path, scan: &str, vp: &str) -> PathBuf {
    skybox_dir(scans, scan).join(format!("{vp}_skybox_small.jpg"))
}

pub fn face_path(scans: &Path, scan: &str, vp: &str, face: usize) -> PathBuf {
    skybox_dir(scans, scan).join(format!("{vp}_skybox{face}_sami.jpg"))
}

/// Reads one viewpoint's skybox, in whichever layout is there (the strip first).
pub fn read_cube(
    scans: &Path,
    scan: &str,
    vp: &str,
    rotation: Rotation,
) -> Result<CubeMap, SkyboxError> {
    let strip = strip_path(scans, scan, vp);
    let faces = if strip.is_file() {
        split_strip(&strip, &decode(&strip)?)?
    } else if face_path(scans, scan, vp, 0).is_file() {
        let mut faces: Vec<Face> = Vec::with_capacity(6);
        for f in 0..6 {
            let path = face_path(scans, scan, vp, f);
            let img = decode(&path)?;
            faces.push(Face {
                width: img.width(),
                height: img.height(),
                data: img.into_raw(),
            });
        }
        faces
            .try_into()
            .unwrap_or_else(|_| unreachable!("six faces pushed"))
    } else {
        return Err(SkyboxError::Io {
            path: strip,
            source: std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!("no such file, nor {vp}_skybox0_sami.jpg … 5 beside it"),
            ),
        });
    };
    Ok(CubeMap { rotation, faces })
}

/// A viewpoint (scan id, index) and its skybox as last read: `None` when it did not read.
type Kept = ((String, Vp), Option<Arc<CubeMap>>);

/// The skyboxes of one world's viewpoints: where they are, how each is turned, the few
/// decoded lately, and which files have been reported unreadable (each once).
pub struct Skyboxes {
    dir: PathBuf,
    /// Per scan, each included viewpoint's pose rotation, by viewpoint index.
    rotations: BTreeMap<String, Vec<Rotation>>,
    /// Most recent last; a viewpoint that did not read is kept as `None`, so it is not
    /// read again on every step.
    recent: Mutex<VecDeque<Kept>>,
    reported: Mutex<BTreeSet<PathBuf>>,
    warnings: Mutex<Vec<String>>,
}

impl std::fmt::Debug for Skyboxes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Skyboxes").field("dir", &self.dir).finish()
    }
}

impl Skyboxes {
    pub fn new(dir: PathBuf, rotations: BTreeMap<String, Vec<Rotation>>) -> Skyboxes {
        Skyboxes {
            dir,
            rotations,
            recent: Mutex::new(VecDeque::new()),
            reported: Mutex::new(BTreeSet::new()),
            warnings: Mutex::new(Vec::new()),
        }
    }

    /// The `v1/scans` folder read.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Viewpoint `vp`'s skybox of `scene`, or `None` when its files are missing or do not
    /// decode (said once per file, in [`Skyboxes::take_warnings`]).
    pub fn cube(&self, scene: &Scene, vp: Vp) -> Option<Arc<CubeMap>> {
        let key = (scene.id.clone(), vp);
        {
            let mut recent = self.recent.lock().unwrap_or_else(|p| p.into_inner());
            if let Some(i) = recent.iter().position(|(k, _)| *k == key) {
                let hit = recent
                    .remove(i)
                    .unwrap_or_else(|| unreachable!("found at {i}"));
                let cube = hit.1.clone();
                recent.push_back(hit);
                return cube;
            }
        }
        // Decoded outside the lock: a page's other requests need not wait for it.
        let cube = self.read(scene, vp);
        let mut recent = self.recent.lock().unwrap_or_else(|p| p.into_inner());
        if !recent.iter().any(|(k, _)| *k == key) {
            if recent.len() >= KEPT {
                recent.pop_front();
            }
            recent.push_back((key, cube.clone()));
        }
        cube
    }

    fn read(&self, scene: &Scene, vp: Vp) -> Option<Arc<CubeMap>> {
        let id = &scene.viewpoints.get(vp)?.id;
        let rotation = self
            .rotations
            .get(&scene.id)
            .and_then(|r| r.get(vp))
            .copied()?;
        let read = if self.dir.is_dir() {
            read_cube(&self.dir, &scene.id, id, rotation)
        } else {
            Err(SkyboxError::Shape {
                path: self.dir.clone(),
                reason: "not a directory (`images=` names Matterport3D's v1/scans folder)".into(),
            })
        };
        match read {
            Ok(cube) => Some(Arc::new(cube)),
            Err(e) => {
                let path = match &e {
                    SkyboxError::Io { path, .. }
                    | SkyboxError::Decode { path, .. }
                    | SkyboxError::Shape { path, .. } => path.clone(),
                };
                let mut reported = self.reported.lock().unwrap_or_else(|p| p.into_inner());
                if reported.insert(path) {
                    self.warnings
                        .lock()
                        .unwrap_or_else(|p| p.into_inner())
                        .push(format!(
                            "{e}; that viewpoint's panorama shows boxes and names"
                        ));
                }
                None
            }
        }
    }

    /// What went wrong since last asked, each unreadable file once: for a front end to say
    /// in its own way (a server's log, a command's stderr, the terminal's status line).
    pub fn take_warnings(&self) -> Vec<String> {
        std::mem::take(&mut *self.warnings.lock().unwrap_or_else(|p| p.into_inner()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A real pose's rotation (17DRP5sb8fy's first viewpoint, rounded).
    const REAL: Rotation = [
        [-0.934, -0.001, -0.357],
        [0.357, -0.02, -0.934],
        [-0.006, -1.0, 0.019],
    ];

    fn dir(heading_deg: f64, elevation_deg: f64) -> [f64; 3] {
        let (h, e) = (heading_deg.to_radians(), elevation_deg.to_radians());
        [h.sin() * e.cos(), h.cos() * e.cos(), e.sin()]
    }

    fn cube(rotation: Rotation) -> CubeMap {
        CubeMap {
            rotation,
            faces: std::array::from_fn(|_| Face {
                width: 1,
                height: 1,
                data: vec![0; 3],
            }),
        }
    }

    /// On a real pose, up is face 0, down face 5, and the walls turn right 1, 2, 3, 4.
    #[test]
    fn a_real_pose_puts_the_ceiling_on_face_0_and_the_walls_in_order() {
        let c = cube(REAL);
        let face = |h, e| face_and_texel(c.cube_direction(dir(h, e))).0;
        assert_eq!(face(0.0, 80.0), 0);
        assert_eq!(face(123.0, -80.0), 5);
        // Which wall faces heading 0 depends on the pose's yaw; then each 90° right is the
        // next face, wrapping 4 → 1.
        let first = face(0.0, 0.0);
        assert!((1..=4).contains(&first));
        for k in 1..4 {
            let expected = (first - 1 + k) % 4 + 1;
            assert_eq!(face(90.0 * k as f64, 0.0), expected, "{k} quarter turns");
        }
        // Turning right moves right across a wall face (s grows), looking up moves up (t
        // shrinks): the faces are upright pictures, not mirrored.
        let at = |h, e| face_and_texel(c.cube_direction(dir(h, e)));
        let (f0, s0, t0) = at(10.0, 0.0);
        let (f1, s1, _) = at(15.0, 0.0);
        let (f2, _, t2) = at(10.0, 10.0);
        assert_eq!((f0, f1, f2), (f0, f0, f0));
        assert!(s1 > s0 && t2 < t0, "{s0} {s1} {t0} {t2}");
    }

    /// What the simulator's camera matrices give, worked through numerically: its view
    /// direction for heading h, elevation e is −Rᵀ·(sin h cos e, cos h cos e, sin e).
    #[test]
    fn the_cube_direction_is_the_simulators_camera_ray() {
        fn mul(a: &Rotation, b: &Rotation) -> Rotation {
            std::array::from_fn(|i| {
                std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum())
            })
        }
        let rot_x = |a: f64| {
            [
                [1.0, 0.0, 0.0],
                [0.0, a.cos(), -a.sin()],
                [0.0, a.sin(), a.cos()],
            ]
        };
        let rot_z = |a: f64| {
            [
                [a.cos(), -a.sin(), 0.0],
                [a.sin(), a.cos(), 0.0],
                [0.0, 0.0, 1.0],
            ]
        };
        let c = cube(REAL);
        for (h, e) in [(0.0f64, 0.0f64), (75.0, 20.0), (-140.0, -30.0)] {
            let (hr, er) = (h.to_radians(), e.to_radians());
            // ModelView = RotateX(−π/2 + e) · RotateZ(π + h) · R; the camera looks down −z.
            let m = mul(
                &mul(
                    &rot_x(-std::f64::consts::FRAC_PI_2 + er),
                    &rot_z(std::f64::consts::PI + hr),
                ),
                &REAL,
            );
            // Rotations invert by transposing (the real pose is orthonormal to 1e-3).
            let ray: [f64; 3] = std::array::from_fn(|j| -m[2][j]);
            let ours = c.cube_direction(dir(h, e));
            for k in 0..3 {
                assert!(
                    (ray[k] - ours[k]).abs() < 5e-3,
                    "{h} {e}: {ray:?} vs {ours:?}"
                );
            }
        }
    }

    #[test]
    fn a_strip_splits_into_six_faces_left_to_right() {
        let mut strip = image::RgbImage::new(6 * 4, 3);
        for (x, _, p) in strip.enumerate_pixels_mut() {
            *p = image::Rgb([(x / 4) as u8 * 40, 0, 0]);
        }
        let faces = split_strip(Path::new("s.jpg"), &strip).unwrap();
        for (f, face) in faces.iter().enumerate() {
            assert_eq!((face.width, face.height), (4, 3));
            assert!(
                face.data.chunks(3).all(|p| p[0] == f as u8 * 40),
                "face {f}"
            );
        }
        let thin = image::RgbImage::new(5, 3);
        assert!(split_strip(Path::new("s.jpg"), &thin).is_err());
    }
}
