//! What the creation form offers to pick from: the synthetic worlds, the real-scan worlds
//! the server's `--data-dir` holds, and the policies of its cache and sessions. Computed by
//! the server (a person should not have to copy a cache file's name from `pretrain`'s
//! output), bounded, and only from the places [`super::places::Places`] lets a request
//! read; anything else is still typed into the form's free-text field.

use std::path::Path;

use serde::Deserialize;

use super::places::Places;

/// One option of a picker: what the form sends, and what a person reads.
#[derive(Debug, Clone, PartialEq)]
pub struct Choice {
    pub value: String,
    pub label: String,
}

/// The form's pickers.
#[derive(Debug, Clone, Default)]
pub struct Offers {
    pub worlds: Vec<Choice>,
    pub policies: Vec<Choice>,
}

/// At most this many of each kind (folders of real scans, cached policies, sessions'
/// policies): a picker stays readable, and listing a large directory stays cheap.
const MOST: usize = 40;

/// The synthetic seeds named in the docs and shipped sessions, and the unshifted variant.
const SYNTH: [(&str, &str); 5] = [
    ("synth", "synthetic houses (seed 0, every shift)"),
    ("synth:4", "synthetic houses, seed 4"),
    (
        "synth:7",
        "synthetic houses, seed 7 (the shipped sessions')",
    ),
    ("synth:7:none", "synthetic houses, seed 7, no shift"),
    ("synth:1", "synthetic houses, seed 1"),
];

const DATASETS: [(&str, &str); 2] = [("r2r", "R2R"), ("reverie", "REVERIE")];
const SPLITS: [&str; 3] = ["train", "val_seen", "val_unseen"];

/// The part of a checkpoint's `.json` sidecar the picker names it by.
#[derive(Deserialize)]
struct Sidecar {
    #[serde(default)]
    world: Option<String>,
}

impl Offers {
    /// The choices for a server whose sessions are under `sessions`, whose policies are
    /// cached in `cache`, reading real scans as `places` allows; `default_world` is
    /// offered whatever it is.
    pub fn of(places: &Places, sessions: &Path, cache: &Path, default_world: &str) -> Offers {
        let mut worlds: Vec<Choice> = SYNTH
            .iter()
            .map(|&(value, label)| Choice {
                value: value.into(),
                label: format!("{value} — {label}"),
            })
            .collect();
        if let Some(root) = places.data_dir() {
            worlds.extend(real_worlds(root));
        }
        let mut policies = Vec::new();
        for (name, path) in files(cache, |n| n.ends_with(".safetensors")) {
            let world = sidecar_world(&path);
            // A cached policy of a world this server cannot open is of no use here.
            if let Some(w) = &world
                && places.world(w).is_ok()
                && !worlds.iter().any(|c| same_world(&c.value, w))
            {
                worlds.push(Choice {
                    value: w.clone(),
                    label: format!("{} — has a cached policy", short(w, places)),
                });
            }
            let kind = match name.starts_with("graph-") {
                true => "graph policy",
                false => "base policy",
            };
            policies.push(Choice {
                label: match &world {
                    Some(w) => format!("{kind} for {} (cache: {name})", short(w, places)),
                    None => format!("cache: {name}"),
                },
                value: name,
            });
        }
        for (name, dir) in dirs(sessions) {
            let file = dir.join("policy.safetensors");
            if file.is_file() {
                let world = sidecar_world(&file);
                policies.push(Choice {
                    value: format!("{name}/policy.safetensors"),
                    label: match world {
                        Some(w) => {
                            format!("session {name}'s starting policy ({})", short(&w, places))
                        }
                        None => format!("session {name}'s starting policy"),
                    },
                });
            }
            if policies.len() >= 2 * MOST {
                break;
            }
        }
        if !worlds.iter().any(|c| same_world(&c.value, default_world)) {
            worlds.insert(
                0,
                Choice {
                    value: default_world.to_string(),
                    label: format!("{} — this server's default", short(default_world, places)),
                },
            );
        }
        Offers { worlds, policies }
    }
}

/// Two spellings of one world (`synth:07`, `synth:7`).
fn same_world(a: &str, b: &str) -> bool {
    crate::world::spec::canonical(a) == crate::world::spec::canonical(b)
}

/// A world as a person reads it: a real one by its dataset and folder under `--data-dir`,
/// never the server's own path.
fn short(spec: &str, places: &Places) -> String {
    use crate::world::spec::WorldSpec;
    match WorldSpec::parse(spec) {
        Ok(WorldSpec::Scans { dir, .. }) => {
            let kind = spec.split(':').next().unwrap_or("");
            let rel = places
                .data_dir()
                .and_then(|root| {
                    std::fs::canonicalize(&dir)
                        .ok()
                        .and_then(|d| d.strip_prefix(root).ok().map(Path::to_path_buf))
                })
                .map(|r| r.display().to_string());
            match rel {
                Some(r) if r.is_empty() => format!("{kind} in --data-dir"),
                Some(r) => format!("{kind} in --data-dir/{r}"),
                None => kind.to_string(),
            }
        }
        _ => spec.to_string(),
    }
}

/// The real-scan worlds in `root` and its folders one level down: a folder holding a
/// dataset's episode file of some split is that dataset's world.
fn real_worlds(root: &Path) -> Vec<Choice> {
    let mut out = Vec::new();
    let folders = std::iter::once((String::new(), root.to_path_buf()))
        .chain(dirs(root).into_iter().map(|(n, p)| (format!("/{n}"), p)));
    for (rel, dir) in folders {
        for (kind, prefix) in DATASETS {
            let splits: Vec<&str> = SPLITS
                .iter()
                .copied()
                .filter(|s| dir.join(format!("{prefix}_{s}.json")).is_file())
                .collect();
            if splits.is_empty() {
                continue;
            }
            out.push(Choice {
                value: format!("{kind}:{}", dir.display()),
                label: format!(
                    "{kind} in --data-dir{rel} ({})",
                    splits.join(", ").replace('_', " ")
                ),
            });
        }
        if out.len() >= MOST {
            break;
        }
    }
    out
}

/// The world a checkpoint was trained on, from its sidecar.
fn sidecar_world(checkpoint: &Path) -> Option<String> {
    let mut side = checkpoint.as_os_str().to_owned();
    side.push(".json");
    let file = std::fs::File::open(side).ok()?;
    let s: Sidecar = serde_json::from_reader(std::io::BufReader::new(file)).ok()?;
    s.world
}

/// The first [`MOST`] entries of `dir` (by name) that `keep` accepts: `(name, path)`.
fn entries(dir: &Path, keep: impl Fn(&Path, &str) -> bool) -> Vec<(String, std::path::PathBuf)> {
    let Ok(read) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    // Bounded before sorting: a huge folder is not read to its end.
    let mut found: Vec<(String, std::path::PathBuf)> = read
        .flatten()
        .take(4096)
        .filter_map(|e| {
            let name = e.file_name().to_str()?.to_string();
            let path = e.path();
            (!name.starts_with('.') && keep(&path, &name)).then_some((name, path))
        })
        .collect();
    found.sort();
    found.truncate(MOST);
    found
}

fn files(dir: &Path, keep: impl Fn(&str) -> bool) -> Vec<(String, std::path::PathBuf)> {
    entries(dir, |p, n| p.is_file() && keep(n))
}

fn dirs(dir: &Path) -> Vec<(String, std::path::PathBuf)> {
    entries(dir, |p, _| p.is_dir())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pickers_list_synth_the_data_dir_and_the_cache_and_nothing_outside() {
        let base = std::env::temp_dir().join(format!("feedtta-offers-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&base);
        let (sessions, cache, data) = (base.join("s"), base.join("c"), base.join("d"));
        for d in [
            &sessions.join("lab-1"),
            &cache,
            &data.join("reverie"),
            &data.join("r2r"),
        ] {
            std::fs::create_dir_all(d).unwrap();
        }
        std::fs::write(data.join("reverie/REVERIE_val_unseen.json"), "[]").unwrap();
        std::fs::write(data.join("r2r/R2R_train.json"), "[]").unwrap();
        std::fs::write(cache.join("base-synth-4.safetensors"), "x").unwrap();
        std::fs::write(
            cache.join("base-synth-4.safetensors.json"),
            r#"{"world": "synth:4", "vocabulary": []}"#,
        )
        .unwrap();
        // A cached policy of a world outside --data-dir names no world to pick.
        std::fs::write(cache.join("base-r2r-etc.safetensors"), "x").unwrap();
        std::fs::write(
            cache.join("base-r2r-etc.safetensors.json"),
            r#"{"world": "r2r:/etc"}"#,
        )
        .unwrap();
        std::fs::write(sessions.join("lab-1/policy.safetensors"), "x").unwrap();
        let places = Places::new(&sessions, &cache, Some(&data));
        let offers = Offers::of(&places, &sessions, &cache, "synth");
        let worlds: Vec<&str> = offers.worlds.iter().map(|c| c.value.as_str()).collect();
        assert_eq!(worlds[0], "synth", "{worlds:?}");
        assert!(worlds.contains(&"synth:7"));
        let root = std::fs::canonicalize(&data).unwrap();
        let reverie = format!("reverie:{}", root.join("reverie").display());
        assert!(worlds.contains(&reverie.as_str()), "{worlds:?}");
        assert!(!worlds.iter().any(|w| w.contains("/etc")), "{worlds:?}");
        // Every world offered opens here, and its label names no server path.
        for c in &offers.worlds {
            assert!(places.world(&c.value).is_ok(), "{}", c.value);
            assert!(!c.label.contains(base.to_str().unwrap()), "{}", c.label);
        }
        let r = offers.worlds.iter().find(|c| c.value == reverie).unwrap();
        assert_eq!(r.label, "reverie in --data-dir/reverie (val unseen)");
        let policies: Vec<&str> = offers.policies.iter().map(|c| c.value.as_str()).collect();
        assert_eq!(
            policies,
            [
                "base-r2r-etc.safetensors",
                "base-synth-4.safetensors",
                "lab-1/policy.safetensors"
            ]
        );
        // Every policy offered is one the server accepts by that name.
        for p in &policies {
            assert!(places.policy(p).is_ok(), "{p}");
        }
        assert_eq!(
            offers.policies[1].label,
            "base policy for synth:4 (cache: base-synth-4.safetensors)"
        );
        // A default world not in the list is offered first.
        let other = Offers::of(&places, &sessions, &cache, "synth:12");
        assert_eq!(other.worlds[0].value, "synth:12");
        // Without --data-dir, no real world.
        let none = Places::new(&sessions, &cache, None);
        let offers = Offers::of(&none, &sessions, &cache, "synth");
        assert!(offers.worlds.iter().all(|c| c.value.starts_with("synth")));
        let _ = std::fs::remove_dir_all(&base);
    }
}
