//! Pictures: the panorama PNG decodes at its stated size and marks what matters; the
//! top-down geometry splits paths by floor.

use feedtta::render::panorama::panorama_size;
use feedtta::render::topdown::TopDown;
use feedtta::render::{PanoramaOptions, render_panorama};
use feedtta::sim::observe;
use feedtta::world::{Split, World};

#[test]
fn panorama_png_decodes_with_the_stated_size_and_is_deterministic() {
    let w = World::from_spec("synth:7").unwrap();
    let ep = &w.episodes(Split::ValUnseen)[0];
    let scene = &w.scenes[ep.scene];
    let pano = observe(scene, ep.start(), ep.heading);
    let opts = PanoramaOptions::default();
    let img = render_panorama(scene, &pano, &opts);
    let bytes = img.encode_png().unwrap();
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes.clone()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let (w_px, h_px) = panorama_size(&opts);
    assert_eq!((info.width, info.height), (w_px, h_px));
    assert_eq!((w_px, h_px), (12 * 128, 14 + 3 * 96 + 14));
    assert_eq!(&buf[..info.buffer_size()], &img.data[..]);
    let again = render_panorama(scene, &pano, &opts).encode_png().unwrap();
    assert_eq!(bytes, again);
    // The candidate markers are drawn in their yellow.
    let yellow = img.data.chunks(3).filter(|p| p == &[255, 220, 0]).count();
    assert!(yellow > 50 * pano.candidates.len().min(1));
}

#[test]
fn each_visible_object_is_painted_in_its_lit_colour() {
    let w = World::from_spec("synth:7").unwrap();
    let ep = &w.episodes(Split::Train)[0];
    let scene = &w.scenes[ep.scene];
    let pano = observe(scene, ep.goal_viewpoint(), 0.0);
    let img = render_panorama(scene, &pano, &PanoramaOptions::default());
    for s in &scene.sightings[ep.goal_viewpoint()] {
        let rgb = scene
            .lighting
            .apply(scene.objects[s.object].attributes.rgb.unwrap());
        assert!(
            img.data.chunks(3).any(|p| p == rgb),
            "object {} ({}) not drawn",
            s.object,
            scene.objects[s.object].category
        );
    }
}

#[test]
fn topdown_paths_split_where_the_floor_changes() {
    let w = World::from_spec("synth:7").unwrap();
    let ep = w
        .episodes(Split::ValUnseen)
        .iter()
        .find(|e| {
            let s = &w.scenes[e.scene];
            s.viewpoints[e.start()].floor != s.viewpoints[e.goal_viewpoint()].floor
        })
        .expect("some episode changes floor");
    let scene = &w.scenes[ep.scene];
    let lines = TopDown::path_polylines(scene, &ep.path);
    assert!(lines.len() >= 2);
    assert_eq!(lines[0].floor, scene.viewpoints[ep.start()].floor);
    let total: usize = lines.iter().map(|l| l.points.len()).sum();
    assert_eq!(total, ep.path.len());
    let map = TopDown::new(scene);
    assert_eq!(map.floors.len(), scene.num_floors());
    let edges: usize = map.floors.iter().map(|f| f.edges.len()).sum();
    let stairs: usize = map.floors.iter().map(|f| f.stair_nodes.len()).sum();
    assert_eq!(edges + stairs / 2, scene.graph.num_edges());
    for f in &map.floors {
        for (_, p) in &f.nodes {
            assert!(p[0] >= f.bounds[0] && p[0] <= f.bounds[2]);
            assert!(p[1] >= f.bounds[1] && p[1] <= f.bounds[3]);
        }
    }
}

/// Issue 37: the object the agent points at is outlined (white, black rim) around each of
/// its boxes, and nothing else changes: REVERIE's truth needs that very object.
#[test]
fn the_grounded_object_is_outlined_where_it_shows() {
    let w = World::from_spec("synth:7").unwrap();
    let ep = &w.episodes(Split::Train)[0];
    let scene = &w.scenes[ep.scene];
    let pano = observe(scene, ep.goal_viewpoint(), 0.0);
    let s = &scene.sightings[ep.goal_viewpoint()][0];
    let plain = render_panorama(scene, &pano, &PanoramaOptions::default());
    let opts = PanoramaOptions {
        grounded: Some(s.object),
        ..PanoramaOptions::default()
    };
    let marked = render_panorama(scene, &pano, &opts);
    let white = |img: &feedtta::render::RgbImage| {
        img.data.chunks(3).filter(|p| p == &[255, 255, 255]).count()
    };
    assert!(white(&marked) > white(&plain) + 20, "an outline was drawn");
    let changed = plain
        .data
        .chunks(3)
        .zip(marked.data.chunks(3))
        .filter(|(a, b)| a != b)
        .count();
    // The frames only: a few rows of pixels around the boxes, not the picture.
    assert!(changed < plain.data.len() / 3 / 10, "{changed}");
}
