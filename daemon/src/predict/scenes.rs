//! Which aircraft are predicted together: the live tick's scenes (issue 15).
//!
//! The core predicts at most [`MAX_AGENTS`] aircraft in one scene (its graph attention
//! network sees only those). With more aircraft in the picture the tick needs several
//! scenes, and a pair split across two has no joint samples: its conflict alert falls back
//! to a constant-velocity projection. So the aircraft that are about to come close must
//! share a scene. Nearness here is the pair's closest approach within the 120 s horizon
//! at constant velocity (the last two observed points), as a multiple of the well-clear
//! volume (`max(h / 1,500 ft, v / 450 ft)`, [`crate::alerts::geometry::pair_geometry`]):
//! two aircraft converging from 5 km are nearer than two parked 1 km apart.
//!
//! The grouping is single linkage with a size cap: pairs in order of nearness (ties by
//! position in the address-sorted input), each joining its two groups when together they
//! fit in a scene. When it ends, no two groups fit together, so at most one group holds
//! half a scene or less and the tick has at most `2n / MAX_AGENTS + 1` scenes. It depends
//! only on the points, so `trajaird eval --db` (which rebuilds each stored scene from its
//! rows) and a rerun give the same scenes.
use crate::alerts::{geometry, Volume};
use trajair_core::model::MAX_AGENTS;

/// The scenes of one tick. `ends[i]` is aircraft i's point 1 s before its last and its last
/// (runway frame, km), the aircraft sorted by address. Returns the scenes as indices into
/// `ends`, each in ascending order, the scenes ordered by their first index. Up to
/// [`MAX_AGENTS`] aircraft make one scene, in address order, as before this grouping.
pub fn group_by_proximity(ends: &[([f64; 3], [f64; 3])]) -> Vec<Vec<usize>> {
    let n = ends.len();
    if n <= MAX_AGENTS {
        return if n == 0 { Vec::new() } else { vec![(0..n).collect()] };
    }
    let tracks: Vec<geometry::Track1s> = ends.iter().map(|(prev, last)| geometry::constant_velocity(*prev, *last)).collect();
    let mut pairs: Vec<(f64, usize, usize)> = Vec::with_capacity(n * (n - 1) / 2);
    for i in 0..n {
        for j in i + 1..n {
            let nearness = geometry::pair_geometry(&tracks[i], &tracks[j], &Volume::WELL_CLEAR).closest.normalised;
            // a NaN point (never produced by the resampler) sorts last rather than first
            pairs.push((if nearness.is_nan() { f64::INFINITY } else { nearness }, i, j));
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut groups = Groups::new(n);
    for (_, i, j) in pairs {
        groups.join_if_fits(i, j, MAX_AGENTS);
    }
    groups.into_scenes()
}

/// Union-find over aircraft indices with each root's group size.
struct Groups {
    parent: Vec<usize>,
    size: Vec<usize>,
}

impl Groups {
    fn new(n: usize) -> Self {
        Groups { parent: (0..n).collect(), size: vec![1; n] }
    }

    fn root(&mut self, mut i: usize) -> usize {
        while self.parent[i] != i {
            self.parent[i] = self.parent[self.parent[i]];
            i = self.parent[i];
        }
        i
    }

    fn join_if_fits(&mut self, i: usize, j: usize, cap: usize) {
        let (a, b) = (self.root(i), self.root(j));
        if a == b || self.size[a] + self.size[b] > cap {
            return;
        }
        let (keep, gone) = if a < b { (a, b) } else { (b, a) };
        self.parent[gone] = keep;
        self.size[keep] += self.size[gone];
    }

    fn into_scenes(mut self) -> Vec<Vec<usize>> {
        let n = self.parent.len();
        let mut by_root: Vec<Vec<usize>> = vec![Vec::new(); n];
        for i in 0..n {
            let r = self.root(i);
            by_root[r].push(i);
        }
        // members were pushed in ascending order; a group's smallest member orders it
        let mut scenes: Vec<Vec<usize>> = by_root.into_iter().filter(|g| !g.is_empty()).collect();
        scenes.sort_by_key(|g| g[0]);
        scenes
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An aircraft at (x, y, z) km moving (vx, vy) km/s.
    fn at(x: f64, y: f64, z: f64, vx: f64, vy: f64) -> ([f64; 3], [f64; 3]) {
        ([x - vx, y - vy, z], [x, y, z])
    }

    #[test]
    fn up_to_a_full_scene_is_one_scene_in_address_order() {
        assert!(group_by_proximity(&[]).is_empty());
        let eight: Vec<_> = (0..8).map(|k| at(10.0 * k as f64, 0.0, 0.6, 0.0, 0.0)).collect();
        assert_eq!(group_by_proximity(&eight), vec![(0..8).collect::<Vec<_>>()]);
    }

    /// Ten aircraft: 0 and 9 (first and last by address) converge head-on from 6 km; the
    /// rest hold still 3 km apart in a line far to the south. Address order would put 0
    /// and 9 in different scenes; proximity puts them together.
    #[test]
    fn converging_aircraft_share_a_scene_whatever_their_addresses() {
        let mut ends: Vec<_> = (0..10).map(|k| at(3.0 * k as f64, -20.0, 0.6, 0.0, 0.0)).collect();
        ends[0] = at(-3.0, 5.0, 0.6, 0.05, 0.0);
        ends[9] = at(3.0, 5.0, 0.6, -0.05, 0.0);
        let scenes = group_by_proximity(&ends);
        assert!(scenes.iter().all(|s| s.len() <= MAX_AGENTS && s.windows(2).all(|w| w[0] < w[1])));
        let mut all: Vec<usize> = scenes.iter().flatten().copied().collect();
        all.sort_unstable();
        assert_eq!(all, (0..10).collect::<Vec<_>>(), "every aircraft in exactly one scene");
        let of = |i: usize| scenes.iter().position(|s| s.contains(&i)).unwrap();
        assert_eq!(of(0), of(9), "{scenes:?}");
        // the parked line joins neighbour by neighbour into one full scene
        assert_eq!(scenes, vec![vec![0, 9], (1..9).collect::<Vec<_>>()]);
    }

    /// Groups never exceed a scene, no two groups fit together when done, and the scene
    /// count stays within the bound, on random pictures of 9 to 40 aircraft.
    #[test]
    fn groups_are_full_enough_and_bounded_on_random_pictures() {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for n in 9..=40 {
            let ends: Vec<_> = (0..n).map(|_| at(next() * 20.0 - 10.0, next() * 20.0 - 10.0, next() * 1.5, next() * 0.1 - 0.05, next() * 0.1 - 0.05)).collect();
            let scenes = group_by_proximity(&ends);
            assert!(scenes.iter().all(|s| !s.is_empty() && s.len() <= MAX_AGENTS), "n {n}: {scenes:?}");
            assert_eq!(scenes.iter().map(Vec::len).sum::<usize>(), n);
            for (a, sa) in scenes.iter().enumerate() {
                for sb in &scenes[a + 1..] {
                    assert!(sa.len() + sb.len() > MAX_AGENTS, "n {n}: two scenes that fit together: {scenes:?}");
                }
            }
            assert!(scenes.len() <= 2 * n / MAX_AGENTS + 1, "n {n}: {} scenes", scenes.len());
            assert!(scenes.windows(2).all(|w| w[0][0] < w[1][0]), "ordered by first index");
        }
    }
}
