//! A viewpoint in words: what a camera there records, by direction. The terminal lists it
//! under the panorama (its cells are too coarse for the picture's labels), and a text-only
//! language-model oracle reads it instead of the image.

use crate::world::{Scene, Vp, view_direction, wrap_angle};

/// Objects seen from `vp`, grouped by their direction relative to `heading` (30° bins,
/// AHEAD first, then clockwise), each as "colour category".
pub fn seen_from(scene: &Scene, vp: Vp, heading: f64) -> Vec<(String, Vec<String>)> {
    let mut by_dir: std::collections::BTreeMap<i64, Vec<String>> = Default::default();
    for s in &scene.sightings[vp] {
        let Some(v) = s
            .views
            .iter()
            .max_by(|a, b| (a.bbox[2] * a.bbox[3]).total_cmp(&(b.bbox[2] * b.bbox[3])))
        else {
            continue;
        };
        let (vh, _) = view_direction(v.view);
        let rel = (wrap_angle(vh - heading).to_degrees() / 30.0).round() as i64 * 30;
        let rel = if rel <= -180 { rel + 360 } else { rel };
        let o = &scene.objects[s.object];
        let name = match &o.attributes.colour {
            Some(c) => format!("{c} {}", o.category),
            None => o.category.clone(),
        };
        by_dir.entry(rel.rem_euclid(360)).or_default().push(name);
    }
    by_dir
        .into_iter()
        .map(|(d, names)| {
            let label = match d {
                0 => "AHEAD".to_string(),
                180 => "BEHIND".to_string(),
                d if d < 180 => format!("R{d}"),
                d => format!("L{}", 360 - d),
            };
            (label, names)
        })
        .collect()
}

/// The final-viewpoint description a text-only judge gets: the place, then the objects in
/// each direction.
pub fn describe_viewpoint(scene: &Scene, vp: Vp, heading: f64) -> String {
    let place = scene
        .region_of(vp)
        .map_or("a room".to_string(), |r| format!("a {}", r.kind));
    let mut out = format!("You are standing in {place}.");
    let seen = seen_from(scene, vp, heading);
    if seen.is_empty() {
        out.push_str(" No objects are visible.");
    }
    for (dir, names) in seen {
        let dir = match dir.as_str() {
            "AHEAD" => "ahead".to_string(),
            "BEHIND" => "behind you".to_string(),
            d if d.starts_with('R') => format!("{} degrees to the right", &d[1..]),
            d => format!("{} degrees to the left", &d[1..]),
        };
        out.push_str(&format!(" {dir}: {}.", names.join(", ")));
    }
    out
}
