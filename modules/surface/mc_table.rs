//! Case tables for marching cubes and marching tetrahedra, generated programmatically at first
//! use (`OnceLock`), not pasted from anyone's table.
//!
//! References: Lorensen & Cline, "Marching cubes", SIGGRAPH 1987 (the idea of a per-configuration
//! table); Nielson & Hamann, "The asymptotic decider: resolving the ambiguity in marching cubes",
//! IEEE Vis 1991 (face decisions); Chernyaev, "Marching cubes 33", CERN CN/95-17, 1995, and
//! Lewiner et al., "Efficient implementation of marching cubes' cases with topological
//! guarantees", JGT 2003 (interior ambiguity, see below).
//!
//! ## Marching cubes table: (configuration, face decisions) → triangles
//! Corner `c` (0..8) sits at `(c & 1, c >> 1 & 1, c >> 2 & 1)`; bit `c` of a configuration is
//! set when that corner is *above* (`v >= iso`; ties by the rule in [`super::mc`]). For each of
//! the 256 configurations and each assignment of the 6 face-decision bits, the surface
//! boundary is built by walking the cube:
//! on every face the edge crossings are joined in pairs (2 crossings → 1 segment; 4 crossings
//! → 2 segments, paired by the face's decision bit), each segment is oriented so that the
//! surface normal points to the *above* side, segments are chained into closed loops, and each
//! loop is fanned into triangles. Because a face's segments depend only on that face's four
//! values and its decision bit, two cells sharing a face always agree: the result is crack-free
//! by construction.
//!
//! Face decision bit (1 = set): the diagonal through the face's *lowest* corner (face-local
//! `00`–`11`) is joined, i.e. the bilinear saddle value lies on that diagonal's side. With
//! `g = v − iso` the test is `D = g00·g11 − g01·g10 ≥ 0` (Nielson–Hamann, multiplied out so no
//! division is needed). `D` is unchanged under `g → −g`, and the tie `D = 0` is broken by
//! position (lowest corner's diagonal), not by sign, so `f → −f, iso → −iso` yields the same
//! segments with reversed orientation.
//!
//! Interior ambiguity: every loop becomes its own disk. This is the "no tunnel" resolution of
//! MC33 (cases 4.1.1, 6.1.1, 7.1–7.3, 10.1.1, 12.1.1, 13.1–13.4 without the tunnel variants):
//! consistent on faces with the trilinear interpolant, closed and crack-free, but it does not
//! run Chernyaev's interior test, so a trilinear tunnel through a cell's interior is not
//! reproduced (documented limitation).
//!
//! ## Marching tetrahedra table: configuration → triangles
//! Kuhn/Freudenthal decomposition into 6 tetrahedra around the main diagonal 0–7. Each face
//! diagonal it implies joins the face's lowest and highest corner, so neighbouring cubes split
//! their shared face the same way and the decomposition is consistent across the grid.
#![allow(clippy::needless_range_loop)]

use std::sync::OnceLock;

/// Directions of the grid edges a vertex may lie on, as corner bit masks (x=1, y=2, z=4).
/// MC uses 1, 2, 4; MT also uses the face diagonals 3, 5, 6 and the body diagonal 7.
pub const EDGE_DIRS: [u8; 7] = [1, 2, 4, 3, 5, 6, 7];

/// A cube-local edge: from corner `a` to corner `a | dir` (`a & dir == 0`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LocalEdge {
    pub a: u8,
    pub dir: u8,
}

impl LocalEdge {
    pub fn b(self) -> u8 {
        self.a | self.dir
    }
}

/// Corner position in the unit cube.
pub fn corner_pos(c: u8) -> [f64; 3] {
    [(c & 1) as f64, ((c >> 1) & 1) as f64, ((c >> 2) & 1) as f64]
}

/// The 12 cube edges, x edges first, then y, then z; within an axis by increasing corner `a`.
pub fn mc_edges() -> &'static [LocalEdge; 12] {
    static E: OnceLock<[LocalEdge; 12]> = OnceLock::new();
    E.get_or_init(|| {
        let mut out = [LocalEdge { a: 0, dir: 1 }; 12];
        let mut n = 0;
        for axis in 0..3u8 {
            let dir = 1u8 << axis;
            for a in 0..8u8 {
                if a & dir == 0 {
                    out[n] = LocalEdge { a, dir };
                    n += 1;
                }
            }
        }
        out
    })
}

/// The 19 edges of the Kuhn decomposition: 12 cube edges (same numbering as [`mc_edges`]),
/// then the face diagonals 0–3, 0–5, 0–6 and their translates, then the body diagonal 0–7.
pub fn mt_edges() -> &'static [LocalEdge; 19] {
    static E: OnceLock<[LocalEdge; 19]> = OnceLock::new();
    E.get_or_init(|| {
        let mut out = [LocalEdge { a: 0, dir: 1 }; 19];
        out[..12].copy_from_slice(mc_edges());
        let mut n = 12;
        for dir in [3u8, 5, 6] {
            for a in 0..8u8 {
                if a & dir == 0 {
                    out[n] = LocalEdge { a, dir };
                    n += 1;
                }
            }
        }
        out[n] = LocalEdge { a: 0, dir: 7 };
        out
    })
}

/// Face `f = 2·axis + side`: its four corners in face-local order `00, 10, 01, 11`
/// (u, v = the two other axes in increasing order).
pub fn face_corners(f: usize) -> [u8; 4] {
    let axis = f / 2;
    let side = (f % 2) as u8;
    let (u, v) = match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    };
    let base = side << axis;
    [
        base,
        base | (1 << u),
        base | (1 << v),
        base | (1 << u) | (1 << v),
    ]
}

/// A generated table: triangles as triples of local edge ids, stored flat with offsets.
pub struct Table {
    /// `offsets[k]..offsets[k+1]` indexes `edges` (3 per triangle) for entry `k`.
    pub offsets: Vec<u32>,
    pub edges: Vec<u8>,
}

impl Table {
    #[inline]
    pub fn tris(&self, k: usize) -> &[u8] {
        &self.edges[self.offsets[k] as usize..self.offsets[k + 1] as usize]
    }
}

/// Marching-cubes tables.
pub struct McTables {
    /// Entry `config · 64 + decisions` (decision bit `f` for face `f`; bits of
    /// non-ambiguous faces are ignored, all 64 masks are filled).
    pub table: Table,
    /// Per configuration: bit `f` set when face `f` has 4 crossings (needs the decider).
    pub ambiguous: [u8; 256],
    /// Per entry: mask of the 12 edges whose crossings average to the [`CENTROID`] vertex.
    pub centroid: Vec<u16>,
    /// Per configuration without ambiguous faces and without a centroid vertex, its entry in
    /// one 16-byte line: byte 0 the number of edge ids (3 per triangle, at most 15), then the
    /// ids. Byte 0 is [`SIMPLE_NONE`] for the other configurations (use `table`). The sweep's
    /// hot path reads 4 KiB instead of three arrays spread over 200 KiB.
    pub simple: Vec<[u8; 16]>,
}

/// Marks a configuration that has no [`McTables::simple`] entry.
pub const SIMPLE_NONE: u8 = u8::MAX;

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn mid(e: LocalEdge) -> [f64; 3] {
    let (p, q) = (corner_pos(e.a), corner_pos(e.b()));
    [
        (p[0] + q[0]) / 2.0,
        (p[1] + q[1]) / 2.0,
        (p[2] + q[2]) / 2.0,
    ]
}

fn is_above(config: u8, c: u8) -> bool {
    config >> c & 1 == 1
}

fn edge_id(a: u8, b: u8) -> usize {
    let (a, b) = if a < b { (a, b) } else { (b, a) };
    mc_edges()
        .iter()
        .position(|e| e.a == a && e.b() == b)
        .unwrap_or(usize::MAX)
}

/// Triangulates a closed loop of crossings (edge ids, oriented) without triangles whose three
/// vertices lie on one cube face and without chords joining two crossings of one face (both
/// would lie in the face, where the neighbour cell can produce the same triangle or chord,
/// giving duplicate triangles or edges with more than two triangles): interval dynamic
/// programming over the polygon, minimising (in-face triangles, then summed squared diagonal
/// length on edge midpoints). The loop is first put in a canonical rotation and direction so
/// that the reversed loop (`f → −f`) gets the same triangles with reversed winding.
fn triangulate_loop(lp: &[usize], tris: &mut Vec<u8>) -> bool {
    let n = lp.len();
    let r0 = (0..n).min_by_key(|&r| lp[r]).unwrap_or(0);
    let fwd: Vec<usize> = (0..n).map(|i| lp[(r0 + i) % n]).collect();
    let reversed = fwd[1] > fwd[n - 1];
    let q: Vec<usize> = if reversed {
        (0..n).map(|i| fwd[(n - i) % n]).collect()
    } else {
        fwd
    };
    let bad =
        |a: usize, b: usize, c: usize| edge_faces(q[a]) & edge_faces(q[b]) & edge_faces(q[c]) != 0;
    let d2 = |a: usize, b: usize| {
        let (p, r) = (mid(mc_edges()[q[a]]), mid(mc_edges()[q[b]]));
        let d = sub(p, r);
        dot(d, d)
    };
    // cost[i][j]: best triangulation of the sub-polygon q[i..=j]; choice[i][j] = apex k.
    let mut cost = vec![vec![(0u32, 0.0f64); n]; n];
    let mut choice = vec![vec![0usize; n]; n];
    for len in 2..n {
        for i in 0..n - len {
            let j = i + len;
            let mut best = (u32::MAX, f64::INFINITY);
            for k in i + 1..j {
                let (c1, c2) = (cost[i][k], cost[k][j]);
                let mut c = (c1.0 + c2.0 + bad(i, k, j) as u32, c1.1 + c2.1);
                if j - i < n - 1 {
                    // Chord (i, j): avoid chords lying in a face (a neighbour may use it too).
                    c.0 += (edge_faces(q[i]) & edge_faces(q[j]) != 0) as u32;
                    c.1 += d2(i, j);
                }
                if c.0 < best.0 || (c.0 == best.0 && c.1 < best.1 - 1e-12) {
                    best = c;
                    choice[i][j] = k;
                }
            }
            cost[i][j] = best;
        }
    }
    if cost[0][n - 1].0 > 0 {
        return false;
    }
    let mut stack = vec![(0usize, n - 1)];
    while let Some((i, j)) = stack.pop() {
        if j < i + 2 {
            continue;
        }
        let k = choice[i][j];
        let t = [q[i], q[k], q[j]];
        // q is the loop in canonical direction; flip back to the loop's own orientation.
        if reversed {
            tris.extend_from_slice(&[t[0] as u8, t[2] as u8, t[1] as u8]);
        } else {
            tris.extend_from_slice(&[t[0] as u8, t[1] as u8, t[2] as u8]);
        }
        stack.push((k, j));
        stack.push((i, k));
    }
    true
}

/// Bit mask of the two faces containing MC edge `e`.
fn edge_faces(e: usize) -> u8 {
    let le = mc_edges()[e];
    let axis = le.dir.trailing_zeros() as usize;
    let mut m = 0u8;
    for b in 0..3 {
        if b != axis {
            m |= 1 << (2 * b + (le.a as usize >> b & 1));
        }
    }
    m
}

/// Builds the loops for one (configuration, decisions) pair; returns fanned triangles.
/// Errors only on an internal inconsistency (tested for all entries).
/// Also returns the mask of the crossings whose mean is the centroid vertex (0 if none).
fn mc_entry(config: u8, decisions: u8) -> Result<(Vec<u8>, u16), String> {
    let mut centroid = 0u16;
    let edges = mc_edges();
    // next[e] = the crossing that follows crossing e along the oriented boundary.
    let mut next = [usize::MAX; 12];
    for f in 0..6 {
        let fc = face_corners(f);
        let axis = f / 2;
        let mut normal = [0.0; 3];
        normal[axis] = if f % 2 == 1 { 1.0 } else { -1.0 };
        // Face edges around the face: 00-10, 10-11, 11-01, 01-00.
        let ring = [
            (fc[0], fc[1]),
            (fc[1], fc[3]),
            (fc[3], fc[2]),
            (fc[2], fc[0]),
        ];
        let crossed: Vec<usize> = ring
            .iter()
            .filter(|(a, b)| is_above(config, *a) != is_above(config, *b))
            .map(|&(a, b)| edge_id(a, b))
            .collect();
        let pairs: Vec<(usize, usize)> = match crossed.len() {
            0 => vec![],
            2 => vec![(crossed[0], crossed[1])],
            4 => {
                // Corners cut off by the two segments: 01 and 10 when the 00–11 diagonal is
                // joined, else 00 and 11. Each segment joins the two crossings next to its corner.
                let joined_main = decisions >> f & 1 == 1;
                let cut = if joined_main {
                    [fc[2], fc[1]]
                } else {
                    [fc[0], fc[3]]
                };
                cut.iter()
                    .map(|&c| {
                        let nb: Vec<usize> = ring
                            .iter()
                            .filter(|(a, b)| *a == c || *b == c)
                            .map(|&(a, b)| edge_id(a, b))
                            .collect();
                        (nb[0], nb[1])
                    })
                    .collect()
            }
            n => return Err(format!("face {f} of config {config} has {n} crossings")),
        };
        for (e1, e2) in pairs {
            let (p, q) = (mid(edges[e1]), mid(edges[e2]));
            let above_end = if is_above(config, edges[e1].a) {
                edges[e1].a
            } else {
                edges[e1].b()
            };
            let m = sub(corner_pos(above_end), p);
            let d = sub(q, p);
            let (s, t) = if dot(cross(d, m), normal) > 0.0 {
                (e1, e2)
            } else {
                (e2, e1)
            };
            if next[s] != usize::MAX {
                return Err(format!("config {config}: crossing {s} has two successors"));
            }
            next[s] = t;
        }
    }
    let mut tris = Vec::new();
    let mut seen = [false; 12];
    for start in 0..12 {
        if next[start] == usize::MAX || seen[start] {
            continue;
        }
        let mut lp = vec![start];
        seen[start] = true;
        let mut e = next[start];
        while e != start {
            if e == usize::MAX || seen[e] || lp.len() > 12 {
                return Err(format!("config {config}/{decisions}: open loop"));
            }
            seen[e] = true;
            lp.push(e);
            e = next[e];
        }
        if !triangulate_loop(&lp, &mut tris) {
            // No triangulation avoids the faces (octagons winding around the cube, MC33
            // classes 10/12/13): fan around an extra vertex at the loop's centroid, id
            // [`CENTROID`]. At most one such loop fits in a cube (it needs ≥ 8 of 12 edges).
            if centroid != 0 {
                return Err(format!("config {config}/{decisions}: two centroid loops"));
            }
            for i in 0..lp.len() {
                centroid |= 1 << lp[i];
                tris.extend_from_slice(&[CENTROID, lp[i] as u8, lp[(i + 1) % lp.len()] as u8]);
            }
        }
    }
    Ok((tris, centroid))
}

/// Local vertex id of a cell's centroid vertex in MC table entries.
pub const CENTROID: u8 = 31;

/// The marching-cubes tables (built once).
pub fn mc_tables() -> &'static McTables {
    static T: OnceLock<McTables> = OnceLock::new();
    T.get_or_init(|| {
        let mut offsets = vec![0u32];
        let mut edges = Vec::new();
        let mut ambiguous = [0u8; 256];
        let mut centroid = Vec::with_capacity(256 * 64);
        for config in 0..256usize {
            for f in 0..6 {
                let fc = face_corners(f);
                let a = |i: usize| is_above(config as u8, fc[i]);
                if a(0) == a(3) && a(1) == a(2) && a(0) != a(1) {
                    ambiguous[config] |= 1 << f;
                }
            }
            let amb = ambiguous[config];
            for dec in 0..64u8 {
                // Decisions on faces that are not ambiguous are ignored: such an entry is a
                // copy of the one with those bits cleared (filled earlier, as it is smaller).
                // So only 2^(ambiguous faces) entries per configuration are built: a process's
                // first extraction (a 23×17×19 u8 volume) took 20–33 ms with all 64 built per
                // configuration, 3–4 ms with this.
                let same = dec & amb;
                if same != dec {
                    let q = config * 64 + same as usize;
                    let (a, b) = (offsets[q] as usize, offsets[q + 1] as usize);
                    edges.extend_from_within(a..b);
                    centroid.push(centroid[q]);
                    offsets.push(edges.len() as u32);
                    continue;
                }
                // An internal inconsistency would be a bug in this file; the test suite checks
                // that no entry fails, so an empty entry here is unreachable in practice.
                let (tris, cm) = mc_entry(config as u8, dec).unwrap_or_default();
                edges.extend_from_slice(&tris);
                centroid.push(cm);
                offsets.push(edges.len() as u32);
            }
        }
        let table = Table { offsets, edges };
        let simple = (0..256usize)
            .map(|config| {
                let mut e = [0u8; 16];
                let tris = table.tris(config * 64);
                if ambiguous[config] == 0 && centroid[config * 64] == 0 && tris.len() < 16 {
                    e[0] = tris.len() as u8;
                    e[1..=tris.len()].copy_from_slice(tris);
                } else {
                    e[0] = SIMPLE_NONE;
                }
                e
            })
            .collect();
        McTables {
            table,
            ambiguous,
            centroid,
            simple,
        }
    })
}

/// The marching-tetrahedra table, indexed by configuration; edge ids index [`mt_edges`].
pub fn mt_table() -> &'static Table {
    static T: OnceLock<Table> = OnceLock::new();
    T.get_or_init(|| {
        let me = mt_edges();
        let eid = |a: u8, b: u8| -> u8 {
            let (a, b) = if a < b { (a, b) } else { (b, a) };
            me.iter().position(|e| e.a == a && e.b() == b).unwrap_or(0) as u8
        };
        let perms = [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ];
        let mut offsets = vec![0u32];
        let mut edges = Vec::new();
        for config in 0..256usize {
            let cfg = config as u8;
            for p in perms {
                let c1 = 1u8 << p[0];
                let c2 = c1 | (1u8 << p[1]);
                let tet = [0u8, c1, c2, 7];
                let up: Vec<u8> = tet.iter().copied().filter(|&c| is_above(cfg, c)).collect();
                let dn: Vec<u8> = tet.iter().copied().filter(|&c| !is_above(cfg, c)).collect();
                let centroid = |s: &[u8]| {
                    let mut m = [0.0; 3];
                    for &c in s {
                        let q = corner_pos(c);
                        for a in 0..3 {
                            m[a] += q[a] / s.len() as f64;
                        }
                    }
                    m
                };
                if up.is_empty() || dn.is_empty() {
                    continue;
                }
                let toward_up = sub(centroid(&up), centroid(&dn));
                let mut emit = |t: [u8; 3]| {
                    let p: Vec<[f64; 3]> = t.iter().map(|&e| mid(me[e as usize])).collect();
                    let n = cross(sub(p[1], p[0]), sub(p[2], p[0]));
                    if dot(n, toward_up) > 0.0 {
                        edges.extend_from_slice(&t);
                    } else {
                        edges.extend_from_slice(&[t[0], t[2], t[1]]);
                    }
                };
                if up.len() == 1 || dn.len() == 1 {
                    let (lone, others) = if up.len() == 1 {
                        (up[0], &dn)
                    } else {
                        (dn[0], &up)
                    };
                    emit([
                        eid(lone, others[0]),
                        eid(lone, others[1]),
                        eid(lone, others[2]),
                    ]);
                } else {
                    let (a, b, c, d) = (up[0], up[1], dn[0], dn[1]);
                    let q = [eid(a, c), eid(a, d), eid(b, d), eid(b, c)];
                    emit([q[0], q[1], q[2]]);
                    emit([q[0], q[2], q[3]]);
                }
            }
            offsets.push(edges.len() as u32);
        }
        Table { offsets, edges }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simple_entries_equal_the_full_table() {
        let t = mc_tables();
        let mut simple = 0;
        for config in 0..256usize {
            let e = &t.simple[config];
            if e[0] == SIMPLE_NONE {
                assert!(
                    t.ambiguous[config] != 0 || t.centroid[config * 64] != 0,
                    "config {config} has no simple entry without need"
                );
                continue;
            }
            simple += 1;
            assert_eq!(t.ambiguous[config], 0);
            for dec in 0..64 {
                assert_eq!(&e[1..=e[0] as usize], t.table.tris(config * 64 + dec));
                assert_eq!(t.centroid[config * 64 + dec], 0);
            }
        }
        // Most configurations have no ambiguous face (the fast path must cover them).
        assert!(simple > 128, "{simple} simple configurations");
    }

    #[test]
    fn the_table_holds_every_entry_as_built_directly() {
        // The table builds only entries whose decisions lie on ambiguous faces and copies the
        // rest: each of the 256 · 64 entries must equal `mc_entry` itself.
        let t = mc_tables();
        for config in 0..=255u8 {
            for dec in 0..64u8 {
                let q = config as usize * 64 + dec as usize;
                let (tris, cm) = mc_entry(config, dec).unwrap_or_else(|e| panic!("{e}"));
                assert_eq!(t.table.tris(q), &tris[..], "{config}/{dec}");
                assert_eq!(t.centroid[q], cm, "{config}/{dec}");
            }
        }
    }

    #[test]
    fn every_mc_entry_builds_closed_loops() {
        for config in 0..=255u8 {
            for dec in 0..64u8 {
                let t = mc_entry(config, dec);
                assert!(t.is_ok(), "{config}/{dec}: {t:?}");
            }
        }
        let t = mc_tables();
        assert_eq!(t.table.tris(0).len(), 0);
        assert_eq!(t.table.tris(255 * 64).len(), 0);
        assert_eq!(t.table.tris(64).len(), 3); // one corner above: one triangle
                                               // The checkerboard configurations have all six faces ambiguous.
        assert_eq!(t.ambiguous[0b0110_1001], 0b11_1111);
        assert_eq!(t.ambiguous[0b1001_0110], 0b11_1111);
        let n_amb = t.ambiguous.iter().filter(|&&m| m != 0).count();
        assert!(n_amb > 0 && n_amb < 256);
    }

    #[test]
    fn mt_edges_are_the_kuhn_edges() {
        let e = mt_edges();
        for x in e.iter() {
            assert_eq!(x.a & x.dir, 0);
        }
        let t = mt_table();
        assert_eq!(t.tris(0).len() + t.tris(255).len(), 0);
        // One corner above: corner 0 is in all 6 tets, corner 1 in 2.
        assert_eq!(t.tris(1).len(), 6 * 3);
        assert_eq!(t.tris(2).len(), 2 * 3);
    }
}
