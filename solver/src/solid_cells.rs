//! Where fluid must never be: the solid cells of the scene's lattice, and a
//! guard that keeps a fluid particle's centre out of them (issue 6: "no
//! particle outside the walls").
//!
//! The wall and dummy particles hold fluid back through the pressure and the
//! collision guard. Where that fails, fluid goes into or through a wall: a
//! wall one lattice layer thick with reachable space on both sides (the L's
//! front wall and gate at 20 mm, 1/60 m and 24 mm) let water at 4 m/s through
//! the closed gate before the PPE learned to keep such walls' pressure
//! (`pressure` module doc; docs/BENCH.md, fifteenth and sixteenth sessions);
//! a lone droplet, whose pressure is 0, rests on a wall through the collision
//! guard alone. The guard here is geometric and does not depend on
//! pressures: every lattice point that [`crate::setup`] found inside a wall or
//! a closed gate owns the cell `[i l0, (i + 1) l0)^D` around it, and a fluid
//! particle whose step ends deeper than [`MARGIN`] inside the union of those
//! cells is moved back along the axes that took it in (free slip along the
//! wall; its velocity into the wall is dropped, as a perfectly inelastic
//! contact).
//!
//! The margin keeps the guard out of ordinary contact: a particle resting on a
//! wall sits about l0 from the wall particles' centres, the collision guard
//! acts below 0.5 l0, and a point deeper than 0.25 l0 into the cells lies
//! within 0.36 l0 of a wall particle's centre or between two of them. So in a
//! run where no fluid enters a wall, the guard changes no bit: it turned back
//! no step in any built-in scene's `concrete-mps run` or any validation case
//! (docs/BENCH.md, sixteenth session). It did act on the built-in dam break
//! stepped to 2.5 s (109 steps of one droplet sliding along the far wall's
//! top) and on `formwork-pour` at 0.04 m (2 in 3 s, at the bars). A band of
//! cells one layer thick still has an inside 0.5 l0 thick, and the guard
//! tests a step's path at points at most 0.25 l0 apart, so a long step (the
//! time control allows Courant numbers up to 1) cannot jump over it.

use nalgebra::SVector;

use crate::lattice::Lattice;

/// How deep (in spacings) a particle's centre may enter the solid cells
/// before the guard moves it back.
pub const MARGIN: f64 = 0.25;

/// The solid cells of one lattice: walls always, gate cells while their
/// gate is closed.
#[derive(Debug, Clone)]
pub struct SolidCells<const D: usize> {
    /// The scene's lattice: one cell per point.
    lattice: Lattice<D>,
    /// One bit per cell: inside a wall.
    wall: Vec<u64>,
    /// One bit per cell: inside a gate (which gate: `gate_cells`); empty
    /// in a scene without gates.
    gate: Vec<u64>,
    /// `(cell, gate)` of every gate cell, by cell.
    gate_cells: Vec<(usize, u16)>,
    /// One bit per cell: a wall or gate cell one lattice layer thick with
    /// reachable space on both sides ([`SolidCells::is_thin`]); empty when
    /// the scene has none.
    thin: Vec<u64>,
}

fn bit(bits: &[u64], i: usize) -> bool {
    bits.get(i / 64).is_some_and(|w| w >> (i % 64) & 1 == 1)
}

fn set(bits: &mut [u64], i: usize) {
    bits[i / 64] |= 1 << (i % 64);
}

impl<const D: usize> SolidCells<D> {
    /// No solid cell yet on `lattice`.
    pub fn new(lattice: Lattice<D>) -> Self {
        let words = lattice.len.div_ceil(64);
        SolidCells {
            lattice,
            wall: vec![0; words],
            gate: Vec::new(),
            gate_cells: Vec::new(),
            thin: Vec::new(),
        }
    }

    /// Marks cell `flat` (the lattice's numbering) as a wall's.
    pub fn mark_wall(&mut self, flat: usize) {
        set(&mut self.wall, flat);
    }

    /// Marks cell `flat` as gate `g`'s. Cells must come in ascending order.
    pub fn mark_gate(&mut self, flat: usize, g: u16) {
        if self.gate.is_empty() {
            self.gate = vec![0; self.wall.len()];
        }
        set(&mut self.gate, flat);
        debug_assert!(self.gate_cells.last().is_none_or(|&(c, _)| c < flat));
        self.gate_cells.push((flat, g));
    }

    /// Marks cell `flat` as one layer of a wall or gate with reachable space
    /// on both sides.
    pub fn mark_thin(&mut self, flat: usize) {
        if self.thin.is_empty() {
            self.thin = vec![0; self.wall.len()];
        }
        set(&mut self.thin, flat);
    }

    /// Whether the wall particle at `x` (a lattice point) is one layer of a
    /// wall or gate with reachable space on both sides: its number density
    /// lacks the solid behind it, whatever the fluid does, so the PPE must
    /// not read it as free surface (`pressure::solve`).
    pub fn is_thin(&self, x: &SVector<f64, D>) -> bool {
        !self.thin.is_empty() && self.cell(x).is_some_and(|c| bit(&self.thin, c))
    }

    /// Heap bytes (capacities).
    pub fn heap_bytes(&self) -> usize {
        crate::mem::vec_bytes(&self.wall)
            + crate::mem::vec_bytes(&self.gate)
            + crate::mem::vec_bytes(&self.gate_cells)
            + crate::mem::vec_bytes(&self.thin)
    }

    /// The cell holding `x`, if it lies on the lattice.
    fn cell(&self, x: &SVector<f64, D>) -> Option<usize> {
        self.lattice.cell_of(x)
    }

    fn solid(&self, flat: usize, gate_open: &[bool]) -> bool {
        if bit(&self.wall, flat) {
            return true;
        }
        if !bit(&self.gate, flat) {
            return false;
        }
        match self.gate_cells.binary_search_by_key(&flat, |e| e.0) {
            Ok(k) => !gate_open
                .get(self.gate_cells[k].1 as usize)
                .copied()
                .unwrap_or(false),
            Err(_) => false,
        }
    }

    /// Whether `x` lies deeper than [`MARGIN`] spacings inside the solid
    /// cells: the box of half-width `MARGIN l0` about it is covered by solid
    /// cells, i.e. the cells of its 2^D corners are all solid (the box is
    /// narrower than a cell, so those are all the cells it touches).
    pub fn is_inside(&self, x: &SVector<f64, D>, gate_open: &[bool]) -> bool {
        if !x.iter().all(|v| v.is_finite()) {
            return false;
        }
        match self.cell(x) {
            Some(c) if self.solid(c, gate_open) => {}
            _ => return false,
        }
        let m = MARGIN * self.lattice.l0;
        (0..1usize << D).all(|corner| {
            let y = SVector::<f64, D>::from_fn(|k, _| {
                if corner >> k & 1 == 1 {
                    x[k] + m
                } else {
                    x[k] - m
                }
            });
            self.cell(&y).is_some_and(|c| self.solid(c, gate_open))
        })
    }

    /// Whether the straight path from `a` to `b` (excluding `a`) enters the
    /// inside ([`SolidCells::is_inside`]): tested at `b` and at points at
    /// most [`MARGIN`] l0 apart before it. The inside of a band of cells one
    /// layer thick is 0.5 l0 thick, so a step that crosses it has more than
    /// 0.5 l0 of its path in it; the time control lets a particle move up to
    /// about one spacing per step (Courant numbers up to 1), and a short step
    /// (the common one) costs one test.
    fn enters(&self, a: &SVector<f64, D>, b: &SVector<f64, D>, gate_open: &[bool]) -> bool {
        if self.is_inside(b, gate_open) {
            return true;
        }
        let h = MARGIN * self.lattice.l0;
        let len2 = (b - a).norm_squared();
        if len2.is_nan() || len2 <= h * h {
            return false;
        }
        // a finite step: the time control bounds it (a non-finite one is
        // refused by the step after the guard)
        let n = (len2.sqrt() / h).ceil().min(1e6) as usize;
        (1..n).any(|k| self.is_inside(&(a + (b - a) * (k as f64 / n as f64)), gate_open))
    }

    /// Keeps a step from `from` to `to` out of the solid cells: when its path
    /// enters the inside (`enters`) and `from` is not inside, the displacement
    /// is applied one axis at a time, and an axis whose move would enter is
    /// dropped, with the velocity component that points that way. Returns
    /// whether it changed anything.
    pub fn keep_out(
        &self,
        from: &SVector<f64, D>,
        to: &mut SVector<f64, D>,
        vel: &mut SVector<f64, D>,
        gate_open: &[bool],
    ) -> bool {
        if !self.enters(from, to, gate_open) || self.is_inside(from, gate_open) {
            return false;
        }
        let mut x = *from;
        for k in 0..D {
            let mut y = x;
            y[k] = to[k];
            if self.enters(&x, &y, gate_open) {
                if vel[k] * (to[k] - from[k]) > 0.0 {
                    vel[k] = 0.0;
                }
            } else {
                x = y;
            }
        }
        *to = x;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// 10 x 10 cells of 0.1 m from the origin; a wall one cell thick at
    /// column 5 (0.5 <= x < 0.6) over rows 0..8, gate 0 over rows 8..10.
    fn one_layer_wall() -> SolidCells<2> {
        // points 0.05 .. 0.95 m: cell index = floor(x / 0.1)
        let lattice = Lattice::new(&[0.05, 0.05], &[0.95, 0.95], 0.1);
        assert_eq!((lattice.lo_index, lattice.dims), ([0, 0], [10, 10]));
        let mut s = SolidCells::new(lattice);
        for row in 0..10 {
            let flat = row * 10 + 5;
            if row < 8 {
                s.mark_wall(flat);
            } else {
                s.mark_gate(flat, 0);
            }
        }
        s
    }

    #[test]
    fn the_margin_decides_what_is_inside() {
        let s = one_layer_wall();
        let closed = [false];
        // the wall's core, 0.525..0.575 along x
        assert!(s.is_inside(&Vector2::new(0.55, 0.35), &closed));
        assert!(s.is_inside(&Vector2::new(0.526, 0.35), &closed));
        // in the wall's cell but within the margin of its face
        assert!(!s.is_inside(&Vector2::new(0.52, 0.35), &closed));
        assert!(!s.is_inside(&Vector2::new(0.58, 0.35), &closed));
        // between two of its cells: still inside (the cells join)
        assert!(s.is_inside(&Vector2::new(0.55, 0.4), &closed));
        // open space, off the lattice, non-finite
        assert!(!s.is_inside(&Vector2::new(0.3, 0.35), &closed));
        assert!(!s.is_inside(&Vector2::new(-5.0, 0.35), &closed));
        assert!(!s.is_inside(&Vector2::new(f64::NAN, 0.35), &closed));
    }

    #[test]
    fn a_gate_is_solid_until_it_opens() {
        let s = one_layer_wall();
        let x = Vector2::new(0.55, 0.9);
        assert!(s.is_inside(&x, &[false]));
        assert!(!s.is_inside(&x, &[true]));
        // the wall below the gate stays
        assert!(s.is_inside(&Vector2::new(0.55, 0.5), &[true]));
    }

    /// A particle stepping into the one-cell wall is stopped at its face
    /// along x and keeps its motion along y; its velocity into the wall is
    /// dropped, the one along it kept.
    #[test]
    fn a_step_into_the_wall_slides_along_it() {
        let s = one_layer_wall();
        let from = Vector2::new(0.49, 0.30);
        let mut to = Vector2::new(0.55, 0.32);
        let mut vel = Vector2::new(3.0, 1.0);
        assert!(s.keep_out(&from, &mut to, &mut vel, &[false]));
        assert_eq!(to, Vector2::new(0.49, 0.32));
        assert_eq!(vel, Vector2::new(0.0, 1.0));
        // a step that stays out is left alone
        let mut to = Vector2::new(0.51, 0.31);
        let mut vel = Vector2::new(3.0, 1.0);
        assert!(!s.keep_out(&from, &mut to, &mut vel, &[false]));
        assert_eq!(to, Vector2::new(0.51, 0.31));
        // with the gate open the same step through the gate's rows passes
        let from = Vector2::new(0.49, 0.90);
        let mut to = Vector2::new(0.55, 0.90);
        assert!(!s.keep_out(&from, &mut to, &mut vel, &[true]));
        assert!(s.keep_out(&from, &mut to, &mut vel, &[false]));
        assert_eq!(to, from);
    }

    /// A step long enough to jump over the wall's inside (0.9 l0 from just
    /// before its face to just after it, both ends outside) is turned back
    /// too: the guard tests the path, not only where it ends.
    #[test]
    fn a_long_step_across_the_wall_is_turned_back() {
        let s = one_layer_wall();
        let from = Vector2::new(0.515, 0.30);
        let mut to = Vector2::new(0.605, 0.30);
        assert!(!s.is_inside(&from, &[false]) && !s.is_inside(&to, &[false]));
        let mut vel = Vector2::new(50.0, 0.0);
        assert!(s.keep_out(&from, &mut to, &mut vel, &[false]));
        assert_eq!(to, from);
        assert_eq!(vel, Vector2::new(0.0, 0.0));
    }

    /// A particle already inside (nothing to go back to) is left where it is.
    #[test]
    fn a_particle_already_inside_is_left_alone() {
        let s = one_layer_wall();
        let from = Vector2::new(0.55, 0.30);
        let mut to = Vector2::new(0.56, 0.30);
        let mut vel = Vector2::new(1.0, 0.0);
        assert!(!s.keep_out(&from, &mut to, &mut vel, &[false]));
        assert_eq!(to, Vector2::new(0.56, 0.30));
    }
}
