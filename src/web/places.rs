//! Where a request may make the server read from: policies from the sessions directory, the
//! cache or `--data-dir`; real-scan worlds from `--data-dir` only. Whatever the request
//! names, the answer is the same whether the file exists or not, and no error echoes what
//! a file holds, so the server cannot be used to probe or read its disk.

use std::path::{Path, PathBuf};

use axum::http::StatusCode;

use super::ApiError;
use crate::world::spec::WorldSpec;

/// The places a server reads from on a request's behalf.
#[derive(Debug, Clone, Default)]
pub struct Places {
    /// Where named policies may be (canonical paths).
    policy_roots: Vec<PathBuf>,
    /// Where real-scan data may be (canonical), if anywhere.
    data_dir: Option<PathBuf>,
}

fn canonical(p: &Path) -> Option<PathBuf> {
    std::fs::canonicalize(p).ok()
}

impl Places {
    /// Policies from `sessions`, `cache` and `data_dir`; real scans from `data_dir`.
    pub fn new(sessions: &Path, cache: &Path, data_dir: Option<&Path>) -> Places {
        let data_dir = data_dir.and_then(canonical);
        let policy_roots = [Some(sessions), Some(cache)]
            .into_iter()
            .flatten()
            .filter_map(canonical)
            .chain(data_dir.clone())
            .collect();
        Places {
            policy_roots,
            data_dir,
        }
    }

    /// Where real-scan data may be read from (canonical), if anywhere.
    pub fn data_dir(&self) -> Option<&Path> {
        self.data_dir.as_deref()
    }

    fn inside(roots: &[PathBuf], p: &Path) -> Option<PathBuf> {
        canonical(p).filter(|c| roots.iter().any(|r| c.starts_with(r)))
    }

    /// The policy file a request names: absolute, or relative to one of the places.
    pub fn policy(&self, name: &str) -> Result<PathBuf, ApiError> {
        let p = Path::new(name);
        let found = if p.is_absolute() {
            Places::inside(&self.policy_roots, p)
        } else {
            self.policy_roots
                .iter()
                .find_map(|r| Places::inside(&self.policy_roots, &r.join(p)))
        };
        found.filter(|c| c.is_file()).ok_or_else(|| {
            ApiError::new(
                StatusCode::BAD_REQUEST,
                "policy: no such checkpoint among those this server offers (the sessions \
                 directory, its cache, --data-dir)",
            )
        })
    }

    /// Checks that a world spec reads only from `--data-dir` (synthetic worlds read
    /// nothing): every path field of the spec ([`WorldSpec::paths`]), with one answer
    /// whether a path is outside, missing or not a folder.
    pub fn world(&self, spec: &str) -> Result<(), ApiError> {
        let parsed =
            WorldSpec::parse(spec).map_err(|e| ApiError::new(StatusCode::BAD_REQUEST, e))?;
        let paths = parsed.paths();
        if paths.is_empty() {
            return Ok(());
        }
        let refused = || {
            ApiError::new(
                StatusCode::BAD_REQUEST,
                format!(
                    "world: real-scan data is read only from the server's --data-dir{}",
                    if self.data_dir.is_none() {
                        " (this server was started without one)"
                    } else {
                        ""
                    }
                ),
            )
        };
        let root = self.data_dir.as_ref().ok_or_else(refused)?;
        let roots = std::slice::from_ref(root);
        for (_, p) in paths {
            if Places::inside(roots, p).is_some() {
                continue;
            }
            // Missing, but inside the data directory by its name alone: said as such, as
            // a wrong path there that exists is said by the world's loader (issue 36,
            // item 8). The folder is the server's to offer; outside it, one answer still.
            if let Some(rel) = lexically_under(root, p) {
                return Err(ApiError::new(
                    StatusCode::BAD_REQUEST,
                    format!(
                        "world: `{}` is not in the server's data directory (--data-dir)",
                        rel.display()
                    ),
                ));
            }
            return Err(refused());
        }
        Ok(())
    }
}

/// `p` relative to `root` when, with its `.` and `..` resolved by name (no link followed),
/// it lies under it.
fn lexically_under(root: &Path, p: &Path) -> Option<PathBuf> {
    use std::path::Component;
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out.strip_prefix(root).ok().map(Path::to_path_buf)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_configured_places_are_read() {
        let base = std::env::temp_dir().join(format!("feedtta-places-{}", std::process::id()));
        let (sessions, cache, data) = (base.join("s"), base.join("c"), base.join("d"));
        for d in [&sessions, &cache, &data.join("r2r")] {
            std::fs::create_dir_all(d).unwrap();
        }
        std::fs::write(cache.join("p.safetensors"), b"x").unwrap();
        let places = Places::new(&sessions, &cache, Some(&data));
        assert!(places.policy("p.safetensors").is_ok());
        assert!(
            places
                .policy(cache.join("p.safetensors").to_str().unwrap())
                .is_ok()
        );
        let outside = places.policy("/etc/passwd").unwrap_err();
        let missing = places.policy("/etc/nothing-here").unwrap_err();
        assert_eq!(outside.body, missing.body, "existence is not revealed");
        assert!(places.policy("../../../../etc/passwd").is_err());
        assert!(places.world("synth:7").is_ok());
        assert!(
            places
                .world(&format!("r2r:{}", data.join("r2r").display()))
                .is_ok()
        );
        let etc = places.world("r2r:/etc").unwrap_err();
        let nowhere = places.world("r2r:/no/such/dir").unwrap_err();
        assert_eq!(etc.body, nowhere.body);
        // Every path field is sandboxed, wordnet's too, with the same answer whether the
        // path exists or not (issue 25, item 5).
        let inside = data.join("r2r").display().to_string();
        for field in crate::world::spec::PATH_FIELDS.map(|f| f.name) {
            let passwd = places
                .world(&format!("r2r:{inside}|{field}=/etc/passwd"))
                .unwrap_err();
            let nowhere = places
                .world(&format!("r2r:{inside}|{field}=/no/such/dir"))
                .unwrap_err();
            assert_eq!(passwd.body, nowhere.body, "{field}");
            assert_eq!(passwd.body, etc.body, "{field}");
            assert!(!passwd.body.to_string().contains("/etc"), "{field}");
        }
        // Inside the data directory, a missing folder is named as one (issue 36, item 8),
        // and `..` out of it is outside.
        let root = canonical(&data).unwrap();
        let missing = places
            .world(&format!("r2r:{}", root.join("r2r-typo").display()))
            .unwrap_err();
        assert!(
            missing.body["error"]
                .as_str()
                .unwrap()
                .contains("`r2r-typo`")
        );
        let escape = places
            .world(&format!("r2r:{}", root.join("../no/such").display()))
            .unwrap_err();
        assert_eq!(escape.body, etc.body);
        let none = Places::new(&sessions, &cache, None);
        assert!(
            none.world(&format!("r2r:{}", data.join("r2r").display()))
                .is_err()
        );
        let _ = std::fs::remove_dir_all(&base);
    }
}
