//! A viewpoint in words: what a camera there records, by direction. The terminal lists it
//! under the panorama (its cells are too coarse for the picture's labels), and a text-only
//! language-model oracle reads it instead of the image.

use std::collections::BTreeSet;

use crate::world::{Scene, Vp, view_direction, wrap_angle};

/// The name of floor `floor` (the viewpoints' [`crate::world::Viewpoint::floor`], 0 the
/// lowest) as people say it: `level 1` for the lowest, counting up. Floors come from the
/// viewpoints' heights alone (the connectivity files name no levels; see the matterport
/// loader), and REVERIE's instructions count the same way, from the lowest storey scanned,
/// basements included: of the 4,935 REVERIE instructions that name a level by number, 92 %
/// name the goal's floor so, against 46 % when counting from the floor at Matterport's
/// height origin. Every surface (maps, panorama, step lines) says floors with this.
pub fn level_name(floor: u8) -> String {
    format!("level {}", u16::from(floor) + 1)
}

/// Objects seen from `vp`, grouped by their direction relative to `heading` (30° bins,
/// AHEAD first, then clockwise), each as "colour category".
pub fn seen_from(scene: &Scene, vp: Vp, heading: f64) -> Vec<(String, Vec<String>)> {
    seen(scene, vp, heading, false)
}

/// How far `object` is from viewpoint `vp` across the floor, in metres, when the world knows
/// where it is (synthetic objects; REVERIE's boxes give no position).
pub fn distance_to(scene: &Scene, vp: Vp, object: usize) -> Option<f64> {
    let o = scene.objects[object].position?;
    let p = scene.viewpoints[vp].position;
    Some((o[0] - p[0]).hypot(o[1] - p[1]))
}

/// What a person judging the episode is shown under the panorama at one step: the room
/// (when the world knows it) and the objects by direction with their size and colour, in
/// words. Nothing about the goal.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct InView {
    pub place: Option<String>,
    /// (direction, names) as [`seen_from`] groups them, each name "size colour category".
    pub by_direction: Vec<(String, Vec<String>)>,
    /// The words that name something in view (object categories, the room's kind),
    /// lower-case: what [`mark_words`] highlights in the instruction.
    pub words: BTreeSet<String>,
    /// Every object's name ends in its distance from here (`yellow cabinet 2.1 m`): the
    /// person can tell whether a stop is within the success radius of the thing named.
    pub distances: bool,
}

impl InView {
    pub fn at(scene: &Scene, vp: Vp, heading: f64) -> InView {
        let region = scene.region_of(vp);
        let mut words: BTreeSet<String> = scene.sightings[vp]
            .iter()
            .flat_map(|s| name_words(&scene.objects[s.object].category))
            .collect();
        words.extend(region.into_iter().flat_map(|r| name_words(&r.kind)));
        InView {
            place: region.map(|r| r.kind.clone()),
            by_direction: seen(scene, vp, heading, true),
            distances: scene.sightings[vp]
                .iter()
                .all(|s| distance_to(scene, vp, s.object).is_some()),
            words,
        }
    }

    /// `AHEAD small yellow cabinet · R90 green plant`, or `no objects`.
    pub fn objects_line(&self) -> String {
        if self.by_direction.is_empty() {
            return "no objects".into();
        }
        let parts: Vec<String> = self
            .by_direction
            .iter()
            .map(|(dir, names)| format!("{dir} {}", names.join(", ")))
            .collect();
        parts.join(" · ")
    }
}

/// The instruction cut into words and the text between them, each word marked when it
/// names something in `words` (a plural `s`/`es` is dropped for the comparison): a reading
/// aid for the person, not a verdict. Concatenated, the pieces give `instruction` back.
pub fn mark_words(instruction: &str, words: &BTreeSet<String>) -> Vec<(String, bool)> {
    let names = |w: &str| names_in(w, words);
    let mut out: Vec<(String, bool)> = Vec::new();
    let mut rest = instruction;
    while !rest.is_empty() {
        let word_len = rest
            .char_indices()
            .find(|(_, c)| !c.is_alphanumeric())
            .map_or(rest.len(), |(i, _)| i);
        let (piece, marked) = if word_len > 0 {
            let w = &rest[..word_len];
            (w, names(w))
        } else {
            let gap = rest
                .char_indices()
                .find(|(_, c)| c.is_alphanumeric())
                .map_or(rest.len(), |(i, _)| i);
            (&rest[..gap], false)
        };
        match out.last_mut() {
            // Unmarked pieces run together, so a line is a few spans, not one per word.
            Some((text, false)) if !marked => text.push_str(piece),
            _ => out.push((piece.to_string(), marked)),
        }
        rest = &rest[piece.len()..];
    }
    out
}

/// The words of an object's or a room's name that can name it in an instruction, lower-case:
/// three letters or more, and not "room" or "area" (the "room" of "dining room" names
/// nothing in particular).
pub fn name_words(name: &str) -> impl Iterator<Item = String> + '_ {
    name.split(|c: char| !c.is_alphanumeric())
        .filter(|w| w.chars().count() >= 3 && !matches!(w.to_lowercase().as_str(), "room" | "area"))
        .map(str::to_lowercase)
}

/// Whether instruction word `w` names one of `words` (case and a plural `s`/`es` aside).
pub fn names_in(w: &str, words: &BTreeSet<String>) -> bool {
    let w = w.to_lowercase();
    words.contains(&w)
        || w.strip_suffix('s').is_some_and(|x| words.contains(x))
        || w.strip_suffix("es").is_some_and(|x| words.contains(x))
}

fn seen(scene: &Scene, vp: Vp, heading: f64, size: bool) -> Vec<(String, Vec<String>)> {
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
        let name = match (&o.attributes.size, size) {
            (Some(z), true) => format!("{z} {name}"),
            _ => name,
        };
        // What a person sees (not a text judge's prompt) says how far it is.
        let name = match (size, distance_to(scene, vp, s.object)) {
            (true, Some(d)) => format!("{name} {d:.1} m"),
            _ => name,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn words_naming_what_is_in_view_are_marked_and_the_text_comes_back_whole() {
        let words: BTreeSet<String> = ["cabinet", "washroom", "plant"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let text = "Find the small yellow Cabinet in the washroom, by the plants; dust it.";
        let pieces = mark_words(text, &words);
        let marked: Vec<&str> = pieces
            .iter()
            .filter(|p| p.1)
            .map(|p| p.0.as_str())
            .collect();
        assert_eq!(marked, ["Cabinet", "washroom", "plants"]);
        assert_eq!(
            pieces.iter().map(|p| p.0.as_str()).collect::<String>(),
            text
        );
        assert_eq!(mark_words("", &words), []);
        assert_eq!(
            mark_words("é café", &words),
            [("é café".to_string(), false)]
        );
    }
}
