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
pub(super) struct PartSpec {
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
pub(super) fn partition(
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

#[cfg(test)]
mod tests {
    use super::*;

    fn group(rows: &[usize]) -> RowGroup {
        RowGroup {
            rows: rows.to_vec(),
        }
    }

    #[test]
    fn block_diagonal_hessian_with_separate_rows_splits() {
        // Variables {0, 2} and {1, 3}; rows 0–1 on the first, row 2 on the second.
        let p = Mat::from_fn(4, 4, |i, j| {
            if i == j {
                2.0
            } else if i % 2 == j % 2 {
                0.5
            } else {
                0.0
            }
        });
        let omega = Mat::from_fn(3, 4, |r, c| match (r, c) {
            (0, 0) | (1, 2) | (2, 3) => 1.0,
            _ => 0.0,
        });
        let parts = partition(&p, &omega, &[group(&[0, 1]), group(&[2])], true);
        assert_eq!(
            parts,
            vec![
                PartSpec {
                    vars: vec![0, 2],
                    groups: vec![0]
                },
                PartSpec {
                    vars: vec![1, 3],
                    groups: vec![1]
                },
            ]
        );
    }

    #[test]
    fn a_group_spanning_two_blocks_merges_them_and_a_coupling_row_too() {
        let p = Mat::<f64>::identity(3, 3);
        let omega = Mat::from_fn(2, 3, |r, c| if r == c { 1.0 } else { 0.0 });
        // One group with rows on variables 0 and 1: they merge; 2 stays alone.
        let parts = partition(&p, &omega, &[group(&[0, 1])], true);
        assert_eq!(parts.len(), 2);
        assert_eq!(parts[0].vars, vec![0, 1]);
        assert_eq!(parts[1].vars, vec![2]);
        assert!(parts[1].groups.is_empty());
        // A single row touching variables 1 and 2 couples them.
        let coupling = Mat::from_fn(1, 3, |_, c| if c == 0 { 0.0 } else { 1.0 });
        let parts = partition(&p, &coupling, &[group(&[0])], true);
        assert_eq!(parts.len(), 2);
        assert_eq!(parts[1].vars, vec![1, 2]);
        assert_eq!(parts[1].groups, vec![0]);
    }

    #[test]
    fn no_split_gives_one_part_and_zero_rows_join_the_first() {
        let p = Mat::<f64>::identity(2, 2);
        let omega = Mat::<f64>::zeros(1, 2);
        let parts = partition(&p, &omega, &[group(&[0])], true);
        assert_eq!(parts.len(), 2);
        assert_eq!(parts[0].groups, vec![0]);
        let parts = partition(&p, &omega, &[group(&[0])], false);
        assert_eq!(parts.len(), 1);
        assert_eq!(parts[0].vars, vec![0, 1]);
    }
}
