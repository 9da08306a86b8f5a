//! Splitting a QP into independent parts, from its data alone.
//!
//! Two variables are coupled when P has a non-zero entry between them or a
//! row of Ω involves both. The connected components of that graph are QPs of
//! their own: with block-diagonal P and rows that each touch one block the
//! minimiser of the whole is the union of the parts' minimisers. A row group
//! must stay whole (its right-hand side may search it as a unit), so all
//! variables touched by one group are merged into one part.
//!
//! Coupling is structural: an entry counts when it is not exactly 0.0. The
//! MPC's per-joint structure comes out exactly zero (products of
//! block-diagonal matrices), so no threshold is needed and none is guessed.

use faer::Mat;

use crate::qp::RowGroup;

/// One independent part: its variables and the row groups living on them.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PartSpec {
    /// Global variable indices, ascending.
    pub vars: Vec<usize>,
    /// Indices into the list of row groups, ascending.
    pub groups: Vec<usize>,
}

struct UnionFind {
    parent: Vec<usize>,
}

impl UnionFind {
    fn new(n: usize) -> Self {
        UnionFind {
            parent: (0..n).collect(),
        }
    }

    fn find(&mut self, mut i: usize) -> usize {
        while self.parent[i] != i {
            self.parent[i] = self.parent[self.parent[i]];
            i = self.parent[i];
        }
        i
    }

    fn union(&mut self, a: usize, b: usize) {
        let (ra, rb) = (self.find(a), self.find(b));
        // The smaller index becomes the root, so roots are each part's first variable.
        if ra < rb {
            self.parent[rb] = ra;
        } else if rb < ra {
            self.parent[ra] = rb;
        }
    }
}

/// The independent parts of the QP (P, Ω) with row groups `groups`; one part
/// holding everything when `split` is false. Parts are ordered by their first
/// variable. A group whose rows involve no variable at all (zero rows) joins
/// the first part.
pub fn partition(
    hessian: &Mat<f64>,
    constraints: &Mat<f64>,
    groups: &[RowGroup],
    split: bool,
) -> Vec<PartSpec> {
    let n = hessian.nrows();
    let mut uf = UnionFind::new(n);
    if split {
        for j in 0..n {
            for i in 0..j {
                if hessian[(i, j)] != 0.0 || hessian[(j, i)] != 0.0 {
                    uf.union(i, j);
                }
            }
        }
        for group in groups {
            let mut first: Option<usize> = None;
            for &r in &group.rows {
                for c in 0..n {
                    if constraints[(r, c)] != 0.0 {
                        match first {
                            None => first = Some(c),
                            Some(f) => uf.union(f, c),
                        }
                    }
                }
            }
        }
    } else {
        for i in 1..n {
            uf.union(0, i);
        }
    }

    let mut root_part = vec![usize::MAX; n];
    let mut parts: Vec<PartSpec> = Vec::new();
    for v in 0..n {
        let root = uf.find(v);
        if root_part[root] == usize::MAX {
            root_part[root] = parts.len();
            parts.push(PartSpec {
                vars: Vec::new(),
                groups: Vec::new(),
            });
        }
        parts[root_part[root]].vars.push(v);
    }
    for (g, group) in groups.iter().enumerate() {
        let var = group
            .rows
            .iter()
            .find_map(|&r| (0..n).find(|&c| constraints[(r, c)] != 0.0));
        let part = match var {
            Some(v) => root_part[uf.find(v)],
            None => 0,
        };
        parts[part].groups.push(g);
    }
    parts
}
