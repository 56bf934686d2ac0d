//! Phrasing instructions for a path: goal-oriented (REVERIE-like) and step-by-step
//! (R2R-like), with ordinals, turns and landmarks.

use super::*;

pub(super) struct Phrasing<'a> {
    pub(super) rng: &'a mut ChaCha8Rng,
    pub(super) domain: Domain,
    pub(super) lang: &'a LanguageShift,
}

pub(super) const ORDINALS: &[&str] = &["first", "second", "third"];
pub(super) const VERBS: &[&str] = &["clean", "wipe", "dust", "check", "inspect"];

impl Phrasing<'_> {
    fn pick<'b>(&mut self, items: &[&'b str]) -> &'b str {
        items.choose(self.rng).copied().unwrap_or("")
    }

    /// Replaces words by their shift synonyms (val-unseen only) and capitalises sentences.
    fn finish(&mut self, text: &str) -> String {
        let mut out = String::with_capacity(text.len() + 8);
        let mut sentence_start = true;
        let pieces: Vec<&str> = text.split(' ').filter(|p| !p.is_empty()).collect();
        for (i, piece) in pieces.iter().enumerate() {
            let core = piece.trim_end_matches([',', '.']);
            let tail = &piece[core.len()..];
            let mut word = core.to_string();
            // "turn around" has no synonym that reads well ("bear around").
            let fixed =
                core == "turn" && pieces.get(i + 1).is_some_and(|n| n.starts_with("around"));
            if self.domain == Domain::Unseen && !fixed {
                let syns = Lexicon::synonyms(core);
                if !syns.is_empty() && self.rng.random_bool(self.lang.synonym_rate) {
                    word = self.pick(syns).to_string();
                }
            }
            if i > 0 {
                out.push(' ');
            }
            if sentence_start {
                let mut chars = word.chars();
                if let Some(c) = chars.next() {
                    out.extend(c.to_uppercase());
                    out.push_str(chars.as_str());
                }
            } else {
                out.push_str(&word);
            }
            out.push_str(tail);
            sentence_start = tail.contains('.');
        }
        if !out.ends_with('.') {
            out.push('.');
        }
        out
    }

    fn paraphrase(&mut self) -> bool {
        self.domain == Domain::Unseen && self.rng.random_bool(self.lang.paraphrase_rate)
    }
}

/// The words that single out `object` among the other objects of its category seen from `vp`.
pub(super) fn describe_object(
    scene: &Scene,
    object: usize,
    vp: Vp,
    rng: &mut ChaCha8Rng,
) -> String {
    let o = &scene.objects[object];
    let rivals: Vec<&SceneObject> = scene.sightings[vp]
        .iter()
        .map(|s| &scene.objects[s.object])
        .filter(|x| x.category == o.category && x.id != o.id)
        .collect();
    let a = &o.attributes;
    let mut words = Vec::new();
    let differs = |f: fn(&ObjectAttributes) -> &Option<String>| {
        rivals.iter().any(|r| f(&r.attributes) != f(a))
    };
    let need = !rivals.is_empty();
    if a.size.is_some() && ((need && differs(|x| &x.size)) || rng.random_bool(0.2)) {
        words.push(a.size.clone().unwrap_or_default());
    }
    if a.colour.is_some() && (need || rng.random_bool(0.6)) {
        words.push(a.colour.clone().unwrap_or_default());
    }
    if a.shape.is_some() && ((need && differs(|x| &x.shape)) || rng.random_bool(0.3)) {
        words.push(a.shape.clone().unwrap_or_default());
    }
    words.push(o.category.clone());
    words.join(" ")
}

/// How to name the goal room so it is not confused with another room of the same type.
pub(super) fn describe_room(scene: &Scene, start: Vp, goal: Vp, rng: &mut ChaCha8Rng) -> String {
    let Some(r) = scene.viewpoints[goal].region else {
        return "room".to_string();
    };
    let region = &scene.regions[r];
    let (sf, gf) = (scene.viewpoints[start].floor, scene.viewpoints[goal].floor);
    let twins = scene
        .regions
        .iter()
        .enumerate()
        .filter(|(i, x)| *i != r && x.kind == region.kind)
        .count();
    let kind = &region.kind;
    if gf != sf && (twins > 0 || rng.random_bool(0.6)) {
        return if gf > sf {
            format!("{kind} upstairs")
        } else {
            format!("{kind} downstairs")
        };
    }
    if twins > 0 && scene.num_floors() > 1 {
        return format!("{kind} on the {} floor", ORDINALS[(gf as usize).min(2)]);
    }
    kind.clone()
}

pub(super) fn goal_instruction(
    scene: &Scene,
    path: &[Vp],
    object: usize,
    ph: &mut Phrasing,
) -> String {
    let goal = path[path.len() - 1];
    let room = describe_room(scene, path[0], goal, ph.rng);
    let obj = describe_object(scene, object, goal, ph.rng);
    let verb = ph.pick(VERBS);
    let text = if ph.paraphrase() {
        match ph.rng.random_range(0..3) {
            0 => format!("head to the {room} and {verb} the {obj}"),
            1 => format!("proceed into the {room}, then {verb} the {obj}"),
            _ => format!("in the {room}, {verb} the {obj}"),
        }
    } else {
        match ph.rng.random_range(0..4) {
            0 => format!("go to the {room} and {verb} the {obj}"),
            1 => format!("walk into the {room} and {verb} the {obj}"),
            2 => format!("{verb} the {obj} in the {room}"),
            _ => format!("find the {obj} in the {room} and {verb} it"),
        }
    };
    ph.finish(&text)
}

pub(super) fn turn_phrase(delta: f64) -> Option<&'static str> {
    let deg = delta.to_degrees();
    if deg.abs() > 135.0 {
        Some("turn around")
    } else if deg < -40.0 {
        Some("turn left")
    } else if deg > 40.0 {
        Some("turn right")
    } else {
        None
    }
}

pub(super) fn landmark(scene: &Scene, vp: Vp, rng: &mut ChaCha8Rng) -> Option<String> {
    let seen = &scene.sightings[vp];
    let s = seen.choose(rng)?;
    let o = &scene.objects[s.object];
    Some(match &o.attributes.colour {
        Some(c) if rng.random_bool(0.7) => format!("{c} {}", o.category),
        _ => o.category.clone(),
    })
}

pub(super) fn step_instruction(
    scene: &Scene,
    path: &[Vp],
    start_heading: f64,
    ph: &mut Phrasing,
) -> String {
    let pos = |v: Vp| scene.viewpoints[v].position;
    let kind = |v: Vp| {
        scene
            .region_of(v)
            .map(|r| r.kind.as_str())
            .unwrap_or("room")
    };
    let heading_at = |i: usize| heading_between(pos(path[i]), pos(path[i + 1]));
    let mut parts: Vec<String> = Vec::new();
    let paraphrase = ph.paraphrase();
    if let Some(t) = turn_phrase(crate::world::wrap_angle(heading_at(0) - start_heading)) {
        parts.push(t.to_string());
    }
    // Runs of consecutive viewpoints in one region.
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for i in 0..path.len() {
        let r = scene.viewpoints[path[i]].region;
        match runs.last_mut() {
            Some((s, e)) if scene.viewpoints[path[*s]].region == r => *e = i,
            _ => runs.push((i, i)),
        }
    }
    let first_kind = kind(path[0]);
    if runs.len() == 1 {
        parts.push(format!("walk across the {first_kind}"));
    }
    for w in 0..runs.len().saturating_sub(1) {
        let (s, _) = runs[w];
        let (ns, ne) = runs[w + 1];
        let here = kind(path[s]);
        let next = kind(path[ns]);
        let mut phrase = match (w, next) {
            (_, "stairs") => {
                let up = pos(path[ne])[2] > pos(path[ns])[2] + 0.1
                    || (ne + 1 < path.len() && pos(path[ne + 1])[2] > pos(path[ns])[2] + 0.1);
                if up {
                    "go up the stairs".to_string()
                } else {
                    "go down the stairs".to_string()
                }
            }
            (0, "hallway") if here != "stairs" => format!("exit the {here} into the hallway"),
            (_, "hallway") => "walk into the hallway".to_string(),
            _ => format!("enter the {next}"),
        };
        // The turn taken where the next region begins.
        if ns + 1 < path.len() && ns >= 1 {
            let delta = crate::world::wrap_angle(heading_at(ns) - heading_at(ns - 1));
            match turn_phrase(delta) {
                Some(t) => phrase = format!("{phrase}, {t}"),
                None if ne > ns && ph.rng.random_bool(0.4) => {
                    phrase = format!("{phrase}, continue straight")
                }
                None => {}
            }
        }
        parts.push(phrase);
        if next == "hallway" && ne > ns && ph.rng.random_bool(0.6) {
            let mid = path[(ns + ne) / 2];
            if let Some(l) = landmark(scene, mid, ph.rng) {
                parts.push(format!("walk past the {l}"));
            }
        }
    }
    let goal = path[path.len() - 1];
    let goal_kind = kind(goal);
    let last_run = runs[runs.len() - 1];
    let stop = if last_run.0 == path.len() - 1 && runs.len() > 1 && goal_kind != "hallway" {
        format!("stop at the {goal_kind} door")
    } else {
        match landmark(scene, goal, ph.rng) {
            Some(l) => format!("stop next to the {l}"),
            None => format!("stop in the {goal_kind}"),
        }
    };
    parts.push(stop);
    let mut text = String::new();
    for (i, p) in parts.iter().enumerate() {
        if i > 0 {
            text.push_str(if i % 2 == 0 { ". " } else { ", " });
            if i % 2 == 1 && i == parts.len() - 1 {
                text.push_str("then ");
            }
        }
        text.push_str(p);
    }
    if paraphrase {
        // Paraphrase: other constructions from the same words.
        text = text
            .replace(
                "walk into the hallway",
                "continue straight into the hallway",
            )
            .replace("stop next to the", "go to the");
    }
    ph.finish(&text)
}
