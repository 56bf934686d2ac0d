//! Navigation graphs: viewpoints joined by undirected edges weighted by Euclidean distance,
//! with all-pairs shortest paths computed once per scene.
//!
//! Distances follow the R2R/REVERIE evaluation: every metric distance is a shortest path over
//! this weighted graph, never a straight line. The all-pairs tables are built with one
//! Dijkstra per viewpoint (graphs are sparse: a Matterport scan has at most a few hundred
//! viewpoints and a handful of edges each), ties broken by viewpoint index so the tables are
//! identical run to run.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

/// Index of a viewpoint inside its scene.
pub type Vp = usize;

/// An undirected weighted graph with precomputed all-pairs shortest paths.
#[derive(Debug, Clone, PartialEq)]
pub struct NavGraph {
    positions: Vec<[f64; 3]>,
    adjacency: Vec<Vec<(Vp, f64)>>,
    /// `dist[i * n + j]`: shortest-path length from `i` to `j` (infinite if unreachable).
    dist: Vec<f64>,
    /// `next[i * n + j]`: the neighbour of `i` on a shortest path towards `j` (`u32::MAX` if
    /// none or `i == j`).
    next: Vec<u32>,
}

#[derive(Copy, Clone, PartialEq)]
struct HeapItem {
    dist: f64,
    node: Vp,
}
impl Eq for HeapItem {}
impl Ord for HeapItem {
    // Min-heap on distance, then on node index, so expansion order is total and stable.
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .dist
            .total_cmp(&self.dist)
            .then_with(|| other.node.cmp(&self.node))
    }
}
impl PartialOrd for HeapItem {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

pub(crate) fn euclidean(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

impl NavGraph {
    /// Builds the graph from positions and undirected edges given as index pairs; duplicate
    /// and self edges are ignored. Edge weight is the Euclidean distance between positions.
    ///
    /// # Panics
    /// If an edge names a viewpoint index out of range (callers validate user input first).
    #[track_caller]
    pub fn new(positions: Vec<[f64; 3]>, edges: &[(Vp, Vp)]) -> Self {
        let n = positions.len();
        let mut adjacency: Vec<Vec<(Vp, f64)>> = vec![Vec::new(); n];
        for &(a, b) in edges {
            assert!(
                a < n && b < n,
                "edge ({a}, {b}) out of range for {n} viewpoints"
            );
            if a == b || adjacency[a].iter().any(|&(x, _)| x == b) {
                continue;
            }
            let w = euclidean(positions[a], positions[b]);
            adjacency[a].push((b, w));
            adjacency[b].push((a, w));
        }
        for list in &mut adjacency {
            list.sort_by_key(|&(x, _)| x);
        }
        let mut dist = vec![f64::INFINITY; n * n];
        let mut next = vec![u32::MAX; n * n];
        let mut heap = BinaryHeap::new();
        let mut parent = vec![u32::MAX; n];
        for target in 0..n {
            // Dijkstra from `target`: the parent of `i` in this tree is the first hop from `i`
            // towards `target`, because the graph is undirected.
            let row = &mut dist[target * n..(target + 1) * n];
            parent.fill(u32::MAX);
            row[target] = 0.0;
            heap.push(HeapItem {
                dist: 0.0,
                node: target,
            });
            while let Some(HeapItem { dist: d, node }) = heap.pop() {
                if d > row[node] {
                    continue;
                }
                for &(nb, w) in &adjacency[node] {
                    let nd = d + w;
                    if nd < row[nb] {
                        row[nb] = nd;
                        parent[nb] = node as u32;
                        heap.push(HeapItem { dist: nd, node: nb });
                    }
                }
            }
            for (i, &p) in parent.iter().enumerate() {
                next[i * n + target] = p;
            }
        }
        // Symmetrise exactly: Dijkstra from each end may differ in the last bit.
        for i in 0..n {
            for j in (i + 1)..n {
                let d = dist[i * n + j].min(dist[j * n + i]);
                dist[i * n + j] = d;
                dist[j * n + i] = d;
            }
        }
        NavGraph {
            positions,
            adjacency,
            dist,
            next,
        }
    }

    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    pub fn position(&self, v: Vp) -> [f64; 3] {
        self.positions[v]
    }

    pub fn positions(&self) -> &[[f64; 3]] {
        &self.positions
    }

    /// Neighbours of `v` with edge lengths, sorted by index.
    pub fn neighbours(&self, v: Vp) -> &[(Vp, f64)] {
        &self.adjacency[v]
    }

    pub fn has_edge(&self, a: Vp, b: Vp) -> bool {
        self.adjacency[a].iter().any(|&(x, _)| x == b)
    }

    /// Every undirected edge once, as `(a, b, length)` with `a < b`.
    pub fn edges(&self) -> impl Iterator<Item = (Vp, Vp, f64)> + '_ {
        self.adjacency.iter().enumerate().flat_map(|(a, list)| {
            list.iter()
                .filter(move |&&(b, _)| a < b)
                .map(move |&(b, w)| (a, b, w))
        })
    }

    pub fn num_edges(&self) -> usize {
        self.adjacency.iter().map(Vec::len).sum::<usize>() / 2
    }

    /// Shortest-path distance over the graph (infinite when disconnected).
    pub fn distance(&self, a: Vp, b: Vp) -> f64 {
        self.dist[a * self.len() + b]
    }

    /// A shortest path `a..=b` (deterministic among ties), or `None` when unreachable.
    pub fn shortest_path(&self, a: Vp, b: Vp) -> Option<Vec<Vp>> {
        let n = self.len();
        if !self.distance(a, b).is_finite() {
            return None;
        }
        let mut path = vec![a];
        let mut cur = a;
        while cur != b {
            let nx = self.next[cur * n + b];
            if nx == u32::MAX {
                return None;
            }
            cur = nx as usize;
            path.push(cur);
        }
        Some(path)
    }

    /// True if every viewpoint reaches every other.
    pub fn is_connected(&self) -> bool {
        self.dist.iter().all(|d| d.is_finite())
    }

    /// Sum of edge lengths along `path`; `None` if two consecutive viewpoints are neither equal
    /// nor adjacent.
    pub fn path_length(&self, path: &[Vp]) -> Option<f64> {
        let mut total = 0.0;
        for w in path.windows(2) {
            if w[0] == w[1] {
                continue;
            }
            let (_, len) = self.adjacency[w[0]].iter().find(|&&(x, _)| x == w[1])?;
            total += len;
        }
        Some(total)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> NavGraph {
        // 0 --3-- 1
        // |       |
        // 4       4
        // |       |
        // 3 --3-- 2    plus a diagonal 0-2 of length 5
        let pos = vec![
            [0.0, 0.0, 0.0],
            [3.0, 0.0, 0.0],
            [3.0, 4.0, 0.0],
            [0.0, 4.0, 0.0],
        ];
        NavGraph::new(pos, &[(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (0, 1)])
    }

    #[test]
    fn distances_and_paths_on_a_square() {
        let g = square();
        assert_eq!(g.num_edges(), 5);
        assert_eq!(g.distance(0, 2), 5.0);
        assert_eq!(g.distance(1, 3), 7.0);
        assert_eq!(g.distance(3, 1), 7.0);
        assert_eq!(g.shortest_path(0, 2), Some(vec![0, 2]));
        let p = g.shortest_path(1, 3).unwrap();
        assert_eq!(g.path_length(&p), Some(7.0));
        assert!(g.is_connected());
        assert_eq!(g.path_length(&[1, 3]), None);
        assert_eq!(g.path_length(&[1, 1, 2]), Some(4.0));
    }

    #[test]
    fn disconnected_graph_reports_infinite_distance() {
        let g = NavGraph::new(vec![[0.0; 3], [1.0, 0.0, 0.0], [5.0, 0.0, 0.0]], &[(0, 1)]);
        assert!(!g.is_connected());
        assert!(g.distance(0, 2).is_infinite());
        assert_eq!(g.shortest_path(0, 2), None);
    }
}
