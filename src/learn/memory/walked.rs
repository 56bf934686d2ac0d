//! The edges a house's kept walks walked, counted, so a walk can be forgotten: what the
//! memory of labels and the map both derive from the paths they keep. The adjacency is
//! shared with every recall (an `Arc`), copied only when a walk changes it while a recall
//! still holds it.

use std::collections::HashMap;
use std::sync::Arc;

use crate::policy::recall::Adjacency;
use crate::world::{Scene, Vp};

#[derive(Debug, Clone, Default)]
pub(super) struct Walked {
    /// Walked edge (lower, higher) → how many kept walks walked it.
    counts: HashMap<(Vp, Vp), u32>,
    adjacency: Arc<Adjacency>,
}

impl Walked {
    /// Counts the edges `path` walked in `scene`.
    pub(super) fn add(&mut self, scene: &Scene, path: &[Vp]) {
        let adjacency = Arc::make_mut(&mut self.adjacency);
        for (a, b) in edges_of(path) {
            let count = self.counts.entry((a, b)).or_default();
            *count += 1;
            if *count > 1 {
                continue;
            }
            let Some(&(_, w)) = scene.graph.neighbours(a).iter().find(|e| e.0 == b) else {
                continue;
            };
            for (x, y) in [(a, b), (b, a)] {
                let list = adjacency.entry(x).or_default();
                let at = list.partition_point(|e| e.0 < y);
                list.insert(at, (y, w));
            }
        }
    }

    /// Forgets the edges of `path`, which [`Walked::add`] counted.
    pub(super) fn remove(&mut self, path: &[Vp]) {
        let adjacency = Arc::make_mut(&mut self.adjacency);
        for (a, b) in edges_of(path) {
            let Some(count) = self.counts.get_mut(&(a, b)) else {
                continue;
            };
            *count -= 1;
            if *count > 0 {
                continue;
            }
            self.counts.remove(&(a, b));
            for (x, y) in [(a, b), (b, a)] {
                if let Some(list) = adjacency.get_mut(&x) {
                    list.retain(|e| e.0 != y);
                    if list.is_empty() {
                        adjacency.remove(&x);
                    }
                }
            }
        }
    }

    /// Whether `a`–`b` (either way) was walked.
    pub(super) fn has(&self, a: Vp, b: Vp) -> bool {
        self.counts.contains_key(&(a.min(b), a.max(b)))
    }

    pub(super) fn adjacency(&self) -> &Arc<Adjacency> {
        &self.adjacency
    }
}

/// The undirected edges a path walked, each once per path, as (lower, higher) viewpoint.
fn edges_of(path: &[Vp]) -> Vec<(Vp, Vp)> {
    let mut out: Vec<(Vp, Vp)> = path
        .windows(2)
        .filter(|p| p[0] != p[1])
        .map(|p| (p[0].min(p[1]), p[0].max(p[1])))
        .collect();
    out.sort_unstable();
    out.dedup();
    out
}
