//! Real panoramas (issue 37, item 1): `|images=DIR` reads a viewpoint's Matterport3D skybox
//! in either layout, and the panorama shows it with the candidates and REVERIE's boxes on
//! the pixels they name; a missing or corrupt skybox falls back to the boxes, said once.
//! Every skybox here is made by the test (tests/common/scans.rs); none is shipped.

mod common;
use common::scans::{
    FACE_RGB, LAMP_BOX, LAMP_RGB, Layout, TOWARD_B, direction, near, write_reverie, write_skybox,
};
use common::{feedtta, scratch, succeeded};

use std::path::{Path, PathBuf};

use feedtta::render::panorama::header_height;
use feedtta::render::{PanoramaOptions, RgbImage, render_panorama};
use feedtta::sim::observe;
use feedtta::world::{VIEW_HEIGHT, VIEW_VFOV_DEG, VIEW_WIDTH, World};

/// World direction through view pixel (`px`, `py`) of a level view at `heading_deg`,
/// worked out here from the pinhole camera (not with the program's own ray).
fn level_view_direction(heading_deg: f64, px: f64, py: f64) -> [f64; 3] {
    let f = (VIEW_HEIGHT as f64 / 2.0) / (VIEW_VFOV_DEG.to_radians() / 2.0).tan();
    let dx = px - VIEW_WIDTH as f64 / 2.0;
    let dy = VIEW_HEIGHT as f64 / 2.0 - py;
    let h = heading_deg + dx.atan2(f).to_degrees();
    let e = dy.atan2((f * f + dx * dx).sqrt()).to_degrees();
    direction(h, e)
}

/// Where the lamp patch is: the centre of its box in view 13 (heading 30°, level).
fn lamp_direction() -> [f64; 3] {
    level_view_direction(
        30.0,
        (LAMP_BOX[0] + LAMP_BOX[2] / 2.0) as f64,
        (LAMP_BOX[1] + LAMP_BOX[3] / 2.0) as f64,
    )
}

/// The REVERIE fixture in `feedtta-SUITE-NAME/`, with a `v1/scans` folder whose `a` and `b`
/// have skyboxes in `layout`; returns (episode folder, scans folder).
fn fixture(name: &str, layout: Layout) -> (PathBuf, PathBuf) {
    let root = scratch("images", name);
    let dir = root.join("reverie");
    std::fs::create_dir_all(&dir).unwrap();
    write_reverie(&dir);
    let scans = root.join("v1/scans");
    for vp in ["a", "b"] {
        write_skybox(&scans, vp, layout, lamp_direction());
    }
    (dir, scans)
}

fn world(dir: &Path, scans: Option<&Path>) -> World {
    let images = scans.map_or(String::new(), |s| format!("|images={}", s.display()));
    World::from_spec(&format!("reverie:{}{images}", dir.display())).unwrap()
}

/// The default panorama at viewpoint `vp`, heading 0, drawn from `world`'s images if any.
fn panorama(world: &World, vp: &str) -> RgbImage {
    let scene = world.scene("fix").unwrap();
    let v = scene.viewpoint_index(vp).unwrap();
    let pano = observe(scene, v, 0.0);
    let opts = PanoramaOptions {
        backdrop: world.skybox(scene, v),
        ..PanoramaOptions::default()
    };
    render_panorama(scene, &pano, &opts)
}

/// Column of heading `deg` when the picture is centred on heading 0 (column 6).
fn column(deg: i64) -> i64 {
    (deg / 30 + 6).rem_euclid(12)
}

#[test]
fn a_candidate_at_a_known_heading_lands_on_the_fixtures_patch_in_both_layouts() {
    for layout in [Layout::Strip, Layout::Faces] {
        let (dir, scans) = fixture(&format!("candidate-{layout:?}"), layout);
        let w = world(&dir, Some(&scans));
        let scene = w.scene("fix").unwrap();
        let a = scene.viewpoint_index("a").unwrap();
        let pano = observe(scene, a, 0.0);
        assert_eq!(pano.candidates.len(), 1);
        assert!((pano.candidates[0].heading.to_degrees() - 90.0).abs() < 1e-9);
        let img = panorama(&w, "a");
        let opts = PanoramaOptions::default();
        let (tw, th) = (opts.tile_width as i64, opts.tile_height as i64);
        let top = header_height(&opts) as i64;
        // Heading 90° level is the centre of the level tile three columns right of ahead,
        // where the marker is drawn; the patch shows around it.
        let (mx, my) = (column(90) * tw + tw / 2, top + th + th / 2);
        // Beside the number, inside the yellow disc.
        let marker = img.pixel((mx + 5) as u32, my as u32);
        assert!(
            near(marker, [255, 220, 0], 0),
            "{layout:?}: marker {marker:?}"
        );
        for (dx, dy) in [(-10, 0), (10, 0), (0, -9)] {
            let p = img.pixel((mx + dx) as u32, (my + dy) as u32);
            assert!(near(p, TOWARD_B, 40), "{layout:?} at {dx},{dy}: {p:?}");
        }
        // Behind (heading 270°) is a wall, not the patch; straight up is face 0, down face 5.
        let behind = img.pixel(
            (column(270) * tw + tw / 2) as u32,
            (top + th + th / 2) as u32,
        );
        assert!(!near(behind, TOWARD_B, 80), "{behind:?}");
        assert!(
            FACE_RGB[1..5].iter().any(|&f| near(behind, f, 30)),
            "{behind:?}"
        );
        for col in 0..12 {
            let x = (col * tw + tw / 2) as u32;
            let up = img.pixel(x, (top + 3) as u32);
            let down = img.pixel(x, (top + 3 * th - 3) as u32);
            assert!(near(up, FACE_RGB[0], 30), "{layout:?} col {col} up {up:?}");
            assert!(
                near(down, FACE_RGB[5], 30),
                "{layout:?} col {col} down {down:?}"
            );
        }
    }
}

#[test]
fn reveries_box_frames_the_fixtures_patch() {
    let (dir, scans) = fixture("lamp", Layout::Strip);
    let w = world(&dir, Some(&scans));
    let img = panorama(&w, "a");
    let opts = PanoramaOptions::default();
    let (sx, sy) = (
        opts.tile_width as f32 / VIEW_WIDTH as f32,
        opts.tile_height as f32 / VIEW_HEIGHT as f32,
    );
    let (x0, y0) = (
        column(30) * opts.tile_width as i64,
        header_height(&opts) as i64 + opts.tile_height as i64,
    );
    let centre = |fx: f32, fy: f32| {
        img.pixel(
            (x0 as f32 + (LAMP_BOX[0] + fx * LAMP_BOX[2]) * sx) as u32,
            (y0 as f32 + (LAMP_BOX[1] + fy * LAMP_BOX[3]) * sy) as u32,
        )
    };
    // The label sits at the box's top left; the middle and the lower right show the patch.
    for (fx, fy) in [(0.5, 0.5), (0.6, 0.6), (0.45, 0.55)] {
        let p = centre(fx, fy);
        assert!(near(p, LAMP_RGB, 40), "{fx},{fy}: {p:?}");
    }
    // Outside the box, the wall.
    let wall = centre(-1.0, 0.5);
    assert!(!near(wall, LAMP_RGB, 80), "{wall:?}");
}

#[test]
fn both_layouts_give_the_same_picture() {
    let (dir, strip) = fixture("same-strip", Layout::Strip);
    let (_, faces) = fixture("same-faces", Layout::Faces);
    let a = panorama(&world(&dir, Some(&strip)), "a");
    let b = panorama(&world(&dir, Some(&faces)), "a");
    assert_eq!((a.width, a.height), (b.width, b.height));
    let diffs: Vec<u8> = a
        .data
        .iter()
        .zip(&b.data)
        .map(|(x, y)| x.abs_diff(*y))
        .collect();
    let mean = diffs.iter().map(|&d| d as f64).sum::<f64>() / diffs.len() as f64;
    // One JPEG of six faces and six JPEGs differ only at 8-pixel block edges' chroma.
    assert!(mean < 1.0, "mean difference {mean}");
    let without = panorama(&world(&dir, None), "a");
    let apart = a
        .data
        .iter()
        .zip(&without.data)
        .filter(|(x, y)| x != y)
        .count();
    assert!(
        apart > a.data.len() / 2,
        "the images change most of the picture"
    );
}

#[test]
fn a_missing_or_corrupt_skybox_falls_back_to_the_boxes_and_is_said_once() {
    let (dir, scans) = fixture("broken", Layout::Strip);
    // b's strip is not a JPEG; c has no files at all.
    let b_strip = scans.join("fix/matterport_skybox_images/b_skybox_small.jpg");
    std::fs::write(&b_strip, b"not a jpeg").unwrap();
    let w = world(&dir, Some(&scans));
    let plain = world(&dir, None);
    let images = w.images.as_ref().unwrap();
    for vp in ["b", "c"] {
        assert_eq!(panorama(&w, vp), panorama(&plain, vp), "{vp} falls back");
    }
    let said = images.take_warnings();
    assert_eq!(said.len(), 2, "{said:?}");
    assert!(said[0].contains(&b_strip.display().to_string()), "{said:?}");
    assert!(said[1].contains("c_skybox_small.jpg"), "{said:?}");
    for vp in ["b", "c", "b"] {
        panorama(&w, vp);
    }
    assert!(images.take_warnings().is_empty(), "each file is said once");
    // The viewpoint that reads still does.
    assert_ne!(panorama(&w, "a"), panorama(&plain, "a"));
}

/// A session made with images opens after they move (its panoramas say so and show the
/// boxes); `--images` naming no folder is refused at once, by name.
#[test]
fn an_images_folder_that_is_not_there_is_said_by_name() {
    let (dir, scans) = fixture("nowhere", Layout::Strip);
    let missing = scans.join("typo");
    let w = World::from_spec(&format!(
        "reverie:{}|images={}",
        dir.display(),
        missing.display()
    ))
    .unwrap();
    assert_eq!(panorama(&w, "a"), panorama(&world(&dir, None), "a"));
    let said = w.images.as_ref().unwrap().take_warnings();
    assert_eq!(said.len(), 1, "{said:?}");
    assert!(said[0].contains(&missing.display().to_string()), "{said:?}");
    let run = feedtta()
        .arg("world")
        .arg("--world")
        .arg(format!("reverie:{}", dir.display()))
        .arg("--images")
        .arg(&missing)
        .output()
        .unwrap();
    assert_eq!(run.status.code(), Some(2));
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains(&missing.display().to_string()), "{err}");
}

#[test]
fn feedtta_render_draws_the_real_panorama() {
    let (dir, scans) = fixture("cli", Layout::Faces);
    let out = dir.join("start.png");
    let run = feedtta()
        .arg("render")
        .arg("--world")
        .arg(format!("reverie:{}", dir.display()))
        .arg("--images")
        .arg(&scans)
        .args(["--episode", "7_31_0", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    succeeded(&run);
    let img = image::open(&out).unwrap().to_rgb8();
    // 128-pixel tiles, text twice the font: header (7 + 7) · 2 px.
    let (tw, th, top) = (128u32, 96u32, 28u32);
    let (mx, my) = (column(90) as u32 * tw + tw / 2, top + th + th / 2);
    // Past the marker's black ring (radius 14 at this size).
    let p = img.get_pixel(mx + 19, my).0;
    assert!(near(p, TOWARD_B, 40), "{p:?}");
    let up = img.get_pixel(tw / 2, top + 3).0;
    assert!(near(up, FACE_RGB[0], 30), "{up:?}");
}

/// The terminal draws the real panorama in its cells (two pixels a cell, `▀`): the
/// skybox's ceiling colour is in the top cells of the picture.
#[test]
fn the_terminal_shows_the_real_panorama_in_its_cells() {
    use feedtta::session::{NewSession, Session, View};
    use feedtta::tui::{App, KeyMap, Reply, ui};
    use ratatui::Terminal;
    use ratatui::backend::TestBackend;
    use ratatui::style::Color;
    let (dir, scans) = fixture("terminal", Layout::Faces);
    let for_session = scratch("images", "terminal-session");
    // Every viewpoint has the skybox, wherever the agent goes.
    write_skybox(&scans, "c", Layout::Faces, lamp_direction());
    let new = NewSession {
        world: format!("reverie:{}|images={}", dir.display(), scans.display()),
        split: feedtta::world::Split::ValUnseen,
        policy: common::shipped_policy(),
        learner: feedtta::learn::LearnerConfig::default(),
        rollout: feedtta::learn::adapt::AdaptConfig::default().rollout,
        seed: 1,
        episodes: None,
        checkpoint_every: 25,
        trajectories: None,
        show_truth: true,
    };
    let s = Session::create(&for_session, &new).unwrap();
    let mut app = App::new(
        s.world().clone(),
        KeyMap::defaults(PathBuf::from("keys.conf")),
        Some("tester".into()),
        true,
    );
    app.on_reply(Reply::View(Box::new(View::of(&s))));
    let (_, _, img) = app.pano.as_ref().expect("a panorama is shown");
    // Inside the middle column's up tile (its left edge is the grid line).
    let up = img.pixel(
        img.width / 2 + 16,
        header_height(&feedtta::tui::app::pano_options()) + 2,
    );
    assert!(near(up, FACE_RGB[0], 30), "{up:?}");
    let mut t = Terminal::new(TestBackend::new(120, 40)).unwrap();
    t.draw(|f| ui::draw(f, &app)).unwrap();
    let ceiling = t
        .backend()
        .buffer()
        .content
        .iter()
        .filter(|c| {
            [c.fg, c.bg]
                .iter()
                .any(|&k| matches!(k, Color::Rgb(r, g, b) if near([r, g, b], FACE_RGB[0], 30)))
        })
        .count();
    assert!(ceiling >= 24, "{ceiling} cells in the ceiling's colour");
}
