//! Candidates: connected components of bright blocks, and the merge of
//! one lamp's stripes into one candidate.

use super::Detector;

#[derive(Debug, Clone, Copy)]
pub(super) struct Component {
    pub(super) bx0: u32,
    pub(super) by0: u32,
    pub(super) bx1: u32,
    pub(super) by1: u32,
}

impl Component {
    /// Grows the box to hold `other` too.
    pub(super) fn extend(&mut self, other: &Component) {
        self.bx0 = self.bx0.min(other.bx0);
        self.by0 = self.by0.min(other.by0);
        self.bx1 = self.bx1.max(other.bx1);
        self.by1 = self.by1.max(other.by1);
    }
}
fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let p = parent[parent[i as usize] as usize];
        parent[i as usize] = p;
        i = p;
    }
    i
}

fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        parent[ra.max(rb) as usize] = ra.min(rb);
    }
}
impl Detector {
    /// Connected components (8-neighbour) of coarse blocks above `gate`.
    pub(super) fn components(&mut self, gate: f32) -> Vec<Component> {
        let (cw, ch) = self.coarse_dims();
        let (cw, ch) = (cw as usize, ch as usize);
        self.parent.clear();
        self.parent.push(0); // label 0: background
        self.row_lit.clear();
        self.row_lit.resize(ch, false);
        for y in 0..ch {
            // Most rows hold nothing above the gate: their brightest block
            // tells, and their labels are neither written nor read.
            if self.row_max.get(y).is_none_or(|&m| m <= gate) {
                continue;
            }
            self.row_lit[y] = true;
            let above_lit = y > 0 && self.row_lit[y - 1];
            for x in 0..cw {
                let i = y * cw + x;
                if self.coarse[i] <= gate {
                    self.labels[i] = 0;
                    continue;
                }
                let mut label = 0u32;
                let neighbours = [
                    (x > 0).then(|| i - 1),
                    (above_lit && x > 0).then(|| i - cw - 1),
                    above_lit.then(|| i - cw),
                    (above_lit && x + 1 < cw).then(|| i - cw + 1),
                ];
                for n in neighbours.into_iter().flatten() {
                    let l = self.labels[n];
                    if l != 0 {
                        if label == 0 {
                            label = l;
                        } else {
                            union(&mut self.parent, label, l);
                        }
                    }
                }
                if label == 0 {
                    label = self.parent.len() as u32;
                    self.parent.push(label);
                }
                self.labels[i] = label;
            }
        }
        // Bounding boxes per root.
        let mut boxes: Vec<Option<Component>> = vec![None; self.parent.len()];
        for y in 0..ch {
            if !self.row_lit[y] {
                continue;
            }
            for x in 0..cw {
                let l = self.labels[y * cw + x];
                if l == 0 {
                    continue;
                }
                let r = find(&mut self.parent, l) as usize;
                let (x, y) = (x as u32, y as u32);
                let block = Component {
                    bx0: x,
                    by0: y,
                    bx1: x,
                    by1: y,
                };
                boxes[r].get_or_insert(block).extend(&block);
            }
        }
        boxes.into_iter().flatten().collect()
    }

    /// Merges components that are stripes of one lamp.
    pub(super) fn merge(&self, comps: &[Component]) -> Vec<(Component, Vec<Component>)> {
        let b = self.cfg.block_px;
        let max_gap_blocks = (self.cfg.max_dark_run_rows / f64::from(b)).ceil() as u32 + 1;
        let mut parent: Vec<u32> = (0..comps.len() as u32).collect();
        let mut order: Vec<usize> = (0..comps.len()).collect();
        order.sort_by_key(|&i| comps[i].by0);
        for (k, &i) in order.iter().enumerate() {
            let a = comps[i];
            for &j in &order[k + 1..] {
                let c = comps[j];
                if c.by0 > a.by1 + max_gap_blocks {
                    break;
                }
                let overlap = c.bx0 <= a.bx1 + 1 && a.bx0 <= c.bx1 + 1;
                // Stripes of one lamp overlap in columns substantially;
                // a speck beside a lamp does not join it.
                let (wa, wc) = (a.bx1 - a.bx0 + 1, c.bx1 - c.bx0 + 1);
                let common = i64::from(a.bx1.min(c.bx1)) - i64::from(a.bx0.max(c.bx0)) + 1;
                let substantial = common * 2 >= i64::from(wa.min(wc)) || wa.min(wc) <= 2;
                // An LED array's chips, side by side in one band of rows,
                // with a block of dark cover between them: a gap no two
                // lamps' images leave (they would touch).
                let rows_shared = i64::from(a.by1.min(c.by1)) - i64::from(a.by0.max(c.by0)) + 1;
                let (ha, hc) = (a.by1 - a.by0 + 1, c.by1 - c.by0 + 1);
                let beside = rows_shared * 2 >= i64::from(ha.min(hc)) && c.bx0 <= a.bx1 + 2 && a.bx0 <= c.bx1 + 2;
                if (overlap && substantial && !(wa.min(wc) <= 1 && wa.max(wc) > 4)) || beside {
                    union(&mut parent, i as u32, j as u32);
                }
            }
        }
        let mut groups: Vec<Option<(Component, Vec<Component>)>> = vec![None; comps.len()];
        for (i, &c) in comps.iter().enumerate() {
            let r = find(&mut parent, i as u32) as usize;
            let (g, members) = groups[r].get_or_insert((c, Vec::new()));
            g.extend(&c);
            members.push(c);
        }
        groups.into_iter().flatten().collect()
    }
}
