//! World specs, parsed in one place: `synth[:SEED[:SHIFTS]]`, `r2r:DIR` and `reverie:DIR`
//! with optional `|FIELD=PATH` parts. Everything that reads a spec goes through
//! [`WorldSpec::parse`]: building the world, the cache of shared worlds and of base
//! policies (keyed by [`WorldSpec::canonical`], so `synth:07` and `synth:+7` are the world
//! `synth:7` and train once; base policies by [`WorldSpec::policy_key`], which leaves out
//! `|images=`, the pictures no policy sees), the CLI's `--connectivity`/`--bbox`/`--wordnet`/
//! `--images` flags (from [`PATH_FIELDS`]) and the server's sandbox (every path of
//! [`WorldSpec::paths`]).

use std::path::{Path, PathBuf};

use super::WorldError;
use super::matterport::{DataPaths, Dataset};
use super::synth;

pub use super::matterport::{PATH_FIELDS, PathField};

/// A parsed world spec.
#[derive(Debug, Clone, PartialEq)]
pub enum WorldSpec {
    Synth {
        seed: u64,
        /// Which of [`synth::SHIFT_NAMES`] are on.
        shifts: [bool; 3],
    },
    Scans {
        dataset: Dataset,
        dir: PathBuf,
        paths: DataPaths,
    },
}

impl WorldSpec {
    pub fn parse(spec: &str) -> Result<WorldSpec, WorldError> {
        let (kind, rest) = spec.split_once(':').unwrap_or((spec, ""));
        match kind {
            "synth" => {
                let mut parts = spec.split(':').skip(1);
                let seed = match parts.next() {
                    None => synth::DEFAULT_SEED,
                    Some(s) => s.parse::<u64>().map_err(|e| WorldError::BadSeed {
                        spec: spec.to_string(),
                        reason: e.to_string(),
                    })?,
                };
                let shifts = match parts.next() {
                    None | Some("all") => [true; 3],
                    Some("none") => [false; 3],
                    Some(list) => {
                        let mut on = [false; 3];
                        for name in list.split('+') {
                            let i = synth::SHIFT_NAMES.iter().position(|s| *s == name).ok_or_else(|| {
                                WorldError::InvalidConfig(format!(
                                    "unknown shift list `{list}` in `{spec}` (expected all, none, or appearance+language+layout)"
                                ))
                            })?;
                            on[i] = true;
                        }
                        on
                    }
                };
                if parts.next().is_some() {
                    return Err(WorldError::UnknownWorld(spec.to_string()));
                }
                Ok(WorldSpec::Synth { seed, shifts })
            }
            _ => {
                let dataset = [Dataset::R2r, Dataset::Reverie]
                    .into_iter()
                    .find(|d| d.kind() == kind)
                    .ok_or_else(|| WorldError::UnknownWorld(spec.to_string()))?;
                let (dir, paths) = super::matterport::parse_location(spec, rest)?;
                Ok(WorldSpec::Scans {
                    dataset,
                    dir,
                    paths,
                })
            }
        }
    }

    /// The one spelling of this world: `synth` (seed 0, every shift), `synth:SEED`,
    /// `synth:SEED:none` or `synth:SEED:appearance+layout` (shifts in a fixed order), and
    /// `KIND:DIR|connectivity=..|bbox=..|wordnet=..|images=..` in that order.
    pub fn canonical(&self) -> String {
        match self {
            WorldSpec::Synth { seed, shifts } => match (seed, shift_list(shifts)) {
                (&synth::DEFAULT_SEED, None) => "synth".to_string(),
                (seed, None) => format!("synth:{seed}"),
                (seed, Some(l)) => format!("synth:{seed}:{l}"),
            },
            WorldSpec::Scans {
                dataset,
                dir,
                paths,
            } => paths.spec(dataset.kind(), dir),
        }
    }

    /// The world as far as a policy can tell: [`WorldSpec::canonical`] without `|images=`
    /// (the pictures are for people; the policy sees boxes and names either way), so a
    /// world with images shares its base policy with the same world without.
    pub fn policy_key(&self) -> String {
        match self {
            WorldSpec::Scans {
                dataset,
                dir,
                paths,
            } => DataPaths {
                images: None,
                ..paths.clone()
            }
            .spec(dataset.kind(), dir),
            WorldSpec::Synth { .. } => self.canonical(),
        }
    }

    /// The world named without machine paths, for titles of files people share: the
    /// canonical spelling of a synthetic world, the dataset of real scans (`reverie`).
    pub fn label(&self) -> String {
        match self {
            WorldSpec::Synth { .. } => self.canonical(),
            WorldSpec::Scans { dataset, .. } => dataset.kind().to_string(),
        }
    }

    /// Every path the spec names, with its field (`dir` for the episode folder): what a
    /// server checks against its `--data-dir`.
    pub fn paths(&self) -> Vec<(&'static str, &Path)> {
        match self {
            WorldSpec::Synth { .. } => Vec::new(),
            WorldSpec::Scans { dir, paths, .. } => {
                let mut out = vec![("dir", dir.as_path())];
                for f in PATH_FIELDS {
                    if let Some(p) = paths.get(f.name) {
                        out.push((f.name, p));
                    }
                }
                out
            }
        }
    }

    /// The world this spec names; `name` is what the world calls itself.
    pub fn build(&self, name: &str) -> Result<super::World, WorldError> {
        match self {
            WorldSpec::Synth { seed, shifts } => {
                let config = synth::SynthConfig::default().with_shifts(*shifts);
                synth::generate(name, *seed, &config)
            }
            WorldSpec::Scans {
                dataset,
                dir,
                paths,
            } => super::matterport::load(*dataset, dir, paths, name),
        }
    }
}

/// The shifts as a spec writes them: `None` for all of them (the default, left out), `none`,
/// or the ones on joined by `+` in [`synth::SHIFT_NAMES`]' order.
fn shift_list(shifts: &[bool; 3]) -> Option<String> {
    match shifts {
        [true, true, true] => None,
        [false, false, false] => Some("none".to_string()),
        on => Some(
            synth::SHIFT_NAMES
                .iter()
                .zip(on)
                .filter(|(_, on)| **on)
                .map(|(s, _)| *s)
                .collect::<Vec<_>>()
                .join("+"),
        ),
    }
}

/// The canonical spelling of `spec`, or `spec` itself when it does not parse (its error
/// comes when the world is built).
pub fn canonical(spec: &str) -> String {
    WorldSpec::parse(spec).map_or_else(|_| spec.to_string(), |s| s.canonical())
}

/// [`WorldSpec::policy_key`] of `spec`, or `spec` itself when it does not parse.
pub fn policy_key(spec: &str) -> String {
    WorldSpec::parse(spec).map_or_else(|_| spec.to_string(), |s| s.policy_key())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aliases_have_one_spelling() {
        for (alias, canon) in [
            ("synth:7", "synth:7"),
            ("synth:07", "synth:7"),
            ("synth:+7", "synth:7"),
            ("synth:7:all", "synth:7"),
            ("synth:7:appearance+language+layout", "synth:7"),
            ("synth:7:layout+appearance", "synth:7:appearance+layout"),
            ("synth:7:none", "synth:7:none"),
            ("synth", "synth"),
            ("synth:0", "synth"),
            (
                "r2r:/d|bbox=/b|connectivity=/c",
                "r2r:/d|connectivity=/c|bbox=/b",
            ),
        ] {
            assert_eq!(canonical(alias), canon, "{alias}");
            assert_eq!(canonical(canon), canon, "{canon} is a fixed point");
        }
        assert!(WorldSpec::parse("synth:x").is_err());
        assert!(WorldSpec::parse("synth:7:colour").is_err());
        assert!(WorldSpec::parse("synth:7:all:x").is_err());
        assert!(WorldSpec::parse("r2r:/d|nope=/x").is_err());
    }

    #[test]
    fn every_path_field_is_listed() {
        let s =
            WorldSpec::parse("reverie:/d|images=/i|connectivity=/c|bbox=/b|wordnet=/w").unwrap();
        let names: Vec<&str> = s.paths().iter().map(|(f, _)| *f).collect();
        assert_eq!(names, ["dir", "connectivity", "bbox", "wordnet", "images"]);
        assert_eq!(
            s.canonical(),
            "reverie:/d|connectivity=/c|bbox=/b|wordnet=/w|images=/i"
        );
        // The pictures change what people see, not what a policy is trained on.
        assert_eq!(
            s.policy_key(),
            "reverie:/d|connectivity=/c|bbox=/b|wordnet=/w"
        );
        assert_eq!(policy_key("synth:07"), "synth:7");
        // Titles name the world without its paths.
        assert_eq!(s.label(), "reverie");
        assert_eq!(WorldSpec::parse("synth:07").unwrap().label(), "synth:7");
    }
}
