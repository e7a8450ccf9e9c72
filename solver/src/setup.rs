//! Build a simulation's particles from a scene: fluid, wall and dummy particles on
//! one lattice (physics.md 5: fluid and walls start on one lattice).
//!
//! Wall ("boundary" in the seed) and dummy ("wall" in the seed) layers are generated
//! only where fluid can reach: a flood fill from the fluid blocks and the inlet
//! through non-solid lattice points (gates count as open), limited to the bounding
//! box of the walls. A solid point within `wall_layers` spacings of reachable space
//! becomes a wall particle, within `wall_layers + dummy_layers` a dummy particle;
//! deeper points are not generated.

use std::collections::VecDeque;

use nalgebra::SVector;

use crate::error::SceneError;
use crate::lattice::Lattice;
use crate::particles::{Particles, NO_GATE};
use crate::scene::{FluidShape, Scene, Solid};
use crate::solid_cells::SolidCells;

/// What `build` returns.
#[derive(Debug, Clone)]
pub struct Built<const D: usize> {
    pub particles: Particles<D>,
    /// Open time of each gate.
    pub gate_open_times: Vec<f64>,
    /// Box in which particles live (beyond it they have escaped).
    pub domain_lo: SVector<f64, D>,
    pub domain_hi: SVector<f64, D>,
    /// Particle ids followed as tracers.
    pub tracer_ids: Vec<u32>,
    /// The lattice cells inside walls and gates, which fluid must not enter.
    pub solid: SolidCells<D>,
}

fn to_vec<const D: usize>(v: &[f64]) -> SVector<f64, D> {
    SVector::<f64, D>::from_fn(|k, _| v.get(k).copied().unwrap_or(0.0))
}

/// Inside a box; a box thinner than one spacing along an axis is widened to one
/// spacing about its centre, so a thin wall always holds a lattice layer.
fn in_box<const D: usize>(x: &SVector<f64, D>, min: &[f64], max: &[f64], l0: f64) -> bool {
    (0..D).all(|k| {
        let (mut a, mut b) = (min[k], max[k]);
        if b - a < l0 {
            let c = 0.5 * (a + b);
            a = c - 0.5 * l0;
            b = c + 0.5 * l0;
        }
        x[k] >= a && x[k] <= b
    })
}

fn dist_to_segment<const D: usize>(
    x: &SVector<f64, D>,
    a: &SVector<f64, D>,
    b: &SVector<f64, D>,
) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 {
        ((x - a).dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (x - (a + ab * t)).norm()
}

fn in_solid<const D: usize>(x: &SVector<f64, D>, s: &Solid, l0: f64) -> bool {
    match s {
        Solid::Box { min, max } => in_box(x, min, max, l0),
        Solid::Polyline { points, thickness } => {
            let half = (0.5 * thickness).max(0.5 * l0);
            points
                .windows(2)
                .any(|w| dist_to_segment(x, &to_vec::<D>(&w[0]), &to_vec::<D>(&w[1])) <= half)
        }
        Solid::Cylinder { a, b, radius } => {
            dist_to_segment(x, &to_vec::<D>(a), &to_vec::<D>(b)) <= radius.max(0.5 * l0)
        }
    }
}

/// Strictly inside a fluid cylinder or frustum: the projection on the axis
/// falls between the end points and the distance from the axis is below the
/// radius there (linear between `radius_a` and `radius_b`).
fn in_fluid_shape<const D: usize>(x: &SVector<f64, D>, f: &FluidShape) -> bool {
    let (a, b, ra, rb) = f.axis();
    let (a, b) = (to_vec::<D>(a), to_vec::<D>(b));
    let ab = b - a;
    let len2 = ab.norm_squared();
    if len2 <= 0.0 {
        return false;
    }
    let t = (x - a).dot(&ab) / len2;
    if t <= 0.0 || t >= 1.0 {
        return false;
    }
    let r = ra + (rb - ra) * t;
    (x - (a + ab * t)).norm() < r
}

const SOLID: u8 = 1;
const GATE: u8 = 2;
const FLUID: u8 = 4;
const REACH: u8 = 8;

/// Refuse a wall that the fluid can touch but that holds only one lattice
/// layer there with nothing behind it: no solid point and no space the fluid
/// can fill. Such a wall's particles miss most of their neighbourhood, so their
/// number density stays below the free-surface threshold and their pressure is
/// held at 0: the wall supports nothing. Before the wall guard
/// (`solid_cells`) fluid went through it (measured: `concrete-mps run lflow
/// --spacing 0.07 --end-time 3` lost 1 of 4 particles through the 0.1 m floor,
/// one layer at that spacing; at 0.06 m, two layers, none). With the guard and
/// this rule switched off nothing is lost, but the fluid rests on the guard
/// instead of on a pressure: `lflow` at 0.07 / 0.08 / 0.1 m had 607 / 795 /
/// 680 steps turned back in 3 s. So the rule stays.
///
/// A thin wall with reachable space on both sides passes: the L's front wall
/// and gate are one layer at 1/60 m and 24 mm, where the hard cases and
/// `validate lflow-convergence` run `lflow`, and they hold its concrete. They
/// did not always hold water: with the gate closed until 3 s, water (1e-3 Pa
/// s) in the column put one particle through the one-layer gate at 4 m/s by
/// 0.76 / 0.95 / 1.54 s at 20 mm / 1/60 m / 24 mm, none at 12 mm (two layers)
/// in 2.9 s (docs/BENCH.md, fifteenth session). Such walls are now marked
/// thin in `solid` (a wall or gate point between two open points on one
/// line): the PPE keeps their pressure where fluid touches them (`pressure`
/// module doc), and the wall guard (`solid_cells`) turns back any step into
/// them (`water_stays_behind_a_closed_one_layer_gate`). The refusal and the
/// marking are one walk over the lattice.
fn refuse_or_mark_one_layer_walls<const D: usize>(
    scene: &Scene,
    lat: &Lattice<D>,
    flags: &[u8],
    face_offsets: &[[i64; D]],
    solid: &mut SolidCells<D>,
) -> Result<(), SceneError> {
    let l0 = scene.particle_spacing;
    let open = |f: u8| f & REACH != 0 && f & (SOLID | GATE) == 0;
    let backed = |f: u8| f & (SOLID | GATE | REACH) != 0;
    for (idx, &f) in flags.iter().enumerate() {
        if !open(f) {
            continue;
        }
        let c = lat.coords(idx);
        for o in face_offsets {
            let step = |k: i64| {
                let mut n = [0i64; D];
                for a in 0..D {
                    n[a] = c[a] as i64 + k * o[a];
                }
                lat.flat(&n)
            };
            let Some(wall) = step(1).filter(|&j| flags[j] & (SOLID | GATE) != 0) else {
                continue;
            };
            let beyond = step(2).map(|j| flags[j]);
            if beyond.is_some_and(open) {
                solid.mark_thin(wall);
                continue;
            }
            if flags[wall] & SOLID == 0 || beyond.is_some_and(backed) {
                continue;
            }
            let x = lat.point(&lat.coords(wall));
            let which = scene
                .walls
                .iter()
                .position(|s| in_solid(&x, s, l0))
                .unwrap_or(0);
            let at: Vec<String> = x.iter().map(|v| format!("{v:.4}")).collect();
            return Err(SceneError::invalid(
                format!("walls[{which}]"),
                format!(
                    "is one particle layer thick at ({}) m at particle_spacing = {} m, with \
                     nothing behind it: its particles would hold no pressure. Make it at least two \
                     spacings ({} m) thick there, or use a finer particle_spacing",
                    at.join(", "),
                    crate::limits::number(l0),
                    crate::limits::number(2.0 * l0)
                ),
            ));
        }
    }
    Ok(())
}

/// Build particles for a scene of dimension D.
pub fn build<const D: usize>(scene: &Scene) -> Result<Built<D>, SceneError> {
    if scene.dimension != D {
        return Err(SceneError::invalid(
            "dimension",
            format!(
                "scene has dimension {}, solver built for {D}",
                scene.dimension
            ),
        ));
    }
    let l0 = scene.particle_spacing;
    let layers_wall = scene.solver.wall_layers as i64;
    let layers_all = layers_wall + scene.solver.dummy_layers as i64;
    let (lo, hi) = crate::scene::validate_bounds(scene);
    let pad = (layers_all as f64 + 1.0) * l0;
    let lat_lo: Vec<f64> = lo.iter().map(|v| v - pad).collect();
    let lat_hi: Vec<f64> = hi.iter().map(|v| v + pad).collect();
    let lat = Lattice::<D>::new(&lat_lo, &lat_hi, l0);
    if lat.len as u64 > scene.solver.max_particles.saturating_mul(8) {
        return Err(SceneError::invalid(
            "particle_spacing",
            format!("the lattice would have {} points, over the limit", lat.len),
        ));
    }

    // Walls-only bounding box, open upward (see `scene::walls_box`): fluid
    // cannot leave it through the flood fill.
    let (wlo, whi) = if scene.walls.is_empty() {
        (lo.clone(), hi.clone())
    } else {
        crate::scene::walls_box(scene)
    };

    let mut flags = vec![0u8; lat.len];
    let mut gate_of = vec![NO_GATE; lat.len];
    for (idx, f) in flags.iter_mut().enumerate() {
        let x = lat.point(&lat.coords(idx));
        if scene.walls.iter().any(|s| in_solid(&x, s, l0)) {
            *f |= SOLID;
            continue;
        }
        if let Some(g) = scene
            .gates
            .iter()
            .position(|g| in_box(&x, &g.min, &g.max, l0))
        {
            *f |= GATE;
            gate_of[idx] = g as u16;
            continue;
        }
        if scene
            .fluid
            .iter()
            .any(|b| (0..D).all(|k| x[k] > b.min[k] && x[k] < b.max[k]))
            || scene.fluid_shapes.iter().any(|f| in_fluid_shape(&x, f))
        {
            *f |= FLUID;
        }
    }

    // Flood fill of reachable space (gates open), inside the walls' bounding box.
    let inside_walls =
        |x: &SVector<f64, D>| (0..D).all(|k| x[k] >= wlo[k] - 1e-12 && x[k] <= whi[k] + 1e-12);
    let mut queue = VecDeque::new();
    for (idx, f) in flags.iter_mut().enumerate() {
        if *f & FLUID != 0 {
            *f |= REACH;
            queue.push_back(idx);
        }
    }
    if let Some(inlet) = &scene.inlet {
        if let Some(idx) = lat.nearest(&to_vec::<D>(&inlet.position)) {
            if flags[idx] & SOLID == 0 && flags[idx] & REACH == 0 {
                flags[idx] |= REACH;
                queue.push_back(idx);
            }
        }
    }
    let face_offsets: Vec<[i64; D]> = Lattice::<D>::offsets(1)
        .into_iter()
        .filter(|o| o.iter().map(|v| v.abs()).sum::<i64>() == 1)
        .collect();
    while let Some(idx) = queue.pop_front() {
        let c = lat.coords(idx);
        for o in &face_offsets {
            let mut n = [0i64; D];
            for k in 0..D {
                n[k] = c[k] as i64 + o[k];
            }
            if let Some(j) = lat.flat(&n) {
                if flags[j] & (SOLID | REACH) == 0 && inside_walls(&lat.point(&lat.coords(j))) {
                    flags[j] |= REACH;
                    queue.push_back(j);
                }
            }
        }
    }

    let mut solid = SolidCells::new(lat.clone());
    for (idx, &f) in flags.iter().enumerate() {
        if f & SOLID != 0 {
            solid.mark_wall(idx);
        } else if f & GATE != 0 {
            solid.mark_gate(idx, gate_of[idx]);
        }
    }
    refuse_or_mark_one_layer_walls(scene, &lat, &flags, &face_offsets, &mut solid)?;

    // Candidates: solid or gate points within Chebyshev distance `layers_all` of
    // reachable open space (a gate point does not count as open for its own layers).
    let open = |f: u8| f & REACH != 0 && f & GATE == 0;
    let open_for_walls = |f: u8| f & REACH != 0;
    let offsets = Lattice::<D>::offsets(layers_all);
    let mut particles = Particles::<D>::empty();
    let mut walls: Vec<(SVector<f64, D>, u16, f64)> = Vec::new();
    let mut dummies: Vec<(SVector<f64, D>, u16, f64)> = Vec::new();
    for idx in 0..lat.len {
        let f = flags[idx];
        let is_gate = f & GATE != 0;
        if f & SOLID == 0 && !is_gate {
            continue;
        }
        let c = lat.coords(idx);
        let mut best = f64::INFINITY;
        for o in &offsets {
            let mut n = [0i64; D];
            for k in 0..D {
                n[k] = c[k] as i64 + o[k];
            }
            if let Some(j) = lat.flat(&n) {
                let fj = flags[j];
                let reachable = if is_gate {
                    open(fj)
                } else {
                    open_for_walls(fj)
                };
                if reachable {
                    let d2: i64 = o.iter().map(|v| v * v).sum();
                    best = best.min(d2 as f64);
                }
            }
        }
        let d = best.sqrt();
        let x = lat.point(&c);
        let gate = gate_of[idx];
        // the solid's surface lies half a spacing beyond the last open lattice point
        let depth = (d - 0.5) * l0;
        if d <= layers_wall as f64 + 1e-9 {
            walls.push((x, gate, depth));
        } else if d <= layers_all as f64 + 1e-9 {
            dummies.push((x, gate, depth));
        }
    }
    for (x, g, depth) in dummies.iter().chain(walls.iter()) {
        particles.pos.push(*x);
        particles.vel.push(SVector::zeros());
        particles.pressure.push(0.0);
        particles.shear_rate.push(0.0);
        particles.id.push(particles.next_id);
        particles.gate.push(*g);
        particles.depth.push(*depth);
        particles.next_id += 1;
    }
    particles.n_dummy = dummies.len();
    particles.n_wall = walls.len();
    for idx in 0..lat.len {
        if flags[idx] & FLUID != 0 {
            particles.push_fluid(lat.point(&lat.coords(idx)), SVector::zeros());
        }
    }
    if particles.n_fluid() == 0 && scene.inlet.is_none() {
        return Err(SceneError::invalid(
            "fluid",
            "the fluid blocks hold no particle at this spacing (all inside walls or too thin)",
        ));
    }
    if particles.len() as u64 > scene.solver.max_particles {
        return Err(SceneError::invalid(
            "particle_spacing",
            format!(
                "{} particles exceed solver.max_particles = {}",
                particles.len(),
                scene.solver.max_particles
            ),
        ));
    }

    // Tracers: the nearest fluid particle to each requested point.
    let fs = particles.fluid_start();
    let tracer_ids = scene
        .observe
        .tracers
        .iter()
        .filter_map(|t| {
            let x = to_vec::<D>(t);
            (fs..particles.len())
                .min_by(|&a, &b| {
                    let da = (particles.pos[a] - x).norm_squared();
                    let db = (particles.pos[b] - x).norm_squared();
                    da.total_cmp(&db)
                })
                .map(|i| particles.id[i])
        })
        .collect();

    // Domain: the lattice box widened by a quarter of its extent, and by a full extent upward.
    let mut domain_lo = SVector::<f64, D>::zeros();
    let mut domain_hi = SVector::<f64, D>::zeros();
    for k in 0..D {
        let ext = lat_hi[k] - lat_lo[k];
        domain_lo[k] = lat_lo[k] - 0.25 * ext;
        domain_hi[k] = lat_hi[k] + 0.25 * ext;
    }
    let up = scene
        .gravity
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(k, _)| k)
        .unwrap_or(D - 1);
    // Splash from a run-up on a wall rises high: leave a full extent above.
    domain_hi[up] += 0.75 * (lat_hi[up] - lat_lo[up]);

    Ok(Built {
        particles,
        gate_open_times: scene.gates.iter().map(|g| g.open_time).collect(),
        domain_lo,
        domain_hi,
        tracer_ids,
        solid,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lflow_has_432_fluid_particles_and_layered_walls() {
        let scene = Scene::builtin("lflow").expect("lflow parses");
        let b = build::<2>(&scene).unwrap();
        assert_eq!(b.particles.n_fluid(), 432);
        assert!(b.particles.n_wall > 0 && b.particles.n_dummy > 0);
        // The gate's particles exist and are walls next to the fluid.
        assert!(b.particles.gate.contains(&0));
        // No wall particle on the outside of the back wall (x < -0.1).
        assert!(b.particles.pos.iter().all(|x| x[0] > -0.1));
        // Every fluid particle has its nearest wall at least ~l0 away.
        let l0 = scene.particle_spacing;
        let fs = b.particles.fluid_start();
        for i in fs..b.particles.len() {
            for j in 0..fs {
                let d = (b.particles.pos[i] - b.particles.pos[j]).norm();
                assert!(d > 0.99 * l0, "fluid {i} too close to wall {j}: {d}");
            }
        }
    }

    /// The lflow floor is 0.1 m thick: one lattice layer at 0.07 m (the point
    /// below it, -0.105 m, lies under the box), two at 0.066 m.
    #[test]
    fn a_floor_one_layer_thick_is_refused_and_two_layers_pass() {
        let mut scene = Scene::builtin("lflow").unwrap();
        scene.particle_spacing = 0.07;
        let e = build::<2>(&scene).unwrap_err().to_string();
        assert!(
            e.contains("walls[1]") && e.contains("one particle layer thick at (0.0350, -0.0350)"),
            "{e}"
        );
        scene.particle_spacing = 0.066;
        assert!(build::<2>(&scene).is_ok());
    }

    /// At 24 mm the L's front wall (1/60 m) is one lattice layer, but the
    /// trough's open space lies behind it: not refused (`validate
    /// lflow-convergence` runs there).
    #[test]
    fn a_thin_wall_with_open_space_behind_it_passes() {
        let mut scene = Scene::builtin("lflow").unwrap();
        scene.particle_spacing = 0.024;
        let b = build::<2>(&scene).unwrap();
        let front: Vec<f64> = b.particles.pos[..b.particles.fluid_start()]
            .iter()
            .filter(|x| x[0] > 0.09 && x[0] < 0.13 && x[1] > 0.3)
            .map(|x| x[0])
            .collect();
        assert!(!front.is_empty());
        assert!(
            front.iter().all(|x| (x - front[0]).abs() < 1e-12),
            "{front:?}"
        );
    }

    /// The solid cells of the built L: its floor and front wall always, its
    /// gate until the gate opens; the column and the trough are open.
    #[test]
    fn the_l_solid_cells_hold_its_walls_and_its_gate_until_it_opens() {
        let scene = Scene::builtin("lflow").unwrap();
        let b = build::<2>(&scene).unwrap();
        let at = |x: f64, y: f64| SVector::<f64, 2>::new(x, y);
        for open in [[false], [true]] {
            assert!(b.solid.is_inside(&at(0.5, -0.05), &open), "floor");
            assert!(b.solid.is_inside(&at(0.108, 0.3), &open), "front wall");
            assert!(!b.solid.is_inside(&at(0.05, 0.1), &open), "column");
            assert!(!b.solid.is_inside(&at(0.5, 0.05), &open), "trough");
        }
        assert!(b.solid.is_inside(&at(0.108, 0.07), &[false]), "closed gate");
        assert!(!b.solid.is_inside(&at(0.108, 0.07), &[true]), "open gate");
    }

    /// At 24 mm the L's front wall and gate are one layer with open space
    /// on both sides: marked thin, the floor not; at the built-in 8.33 mm
    /// they are two layers and nothing is thin.
    #[test]
    fn one_layer_walls_with_open_space_behind_are_marked_thin() {
        let mut scene = Scene::builtin("lflow").unwrap();
        scene.particle_spacing = 0.024;
        let b = build::<2>(&scene).unwrap();
        let at = |x: f64, y: f64| SVector::<f64, 2>::new(x, y);
        assert!(b.solid.is_thin(&at(0.108, 0.3)), "front wall");
        assert!(b.solid.is_thin(&at(0.108, 0.06)), "gate");
        assert!(!b.solid.is_thin(&at(0.3, -0.012)), "floor");
        assert!(!b.solid.is_thin(&at(-0.012, 0.3)), "back wall");
        let b = build::<2>(&Scene::builtin("lflow").unwrap()).unwrap();
        let fs = b.particles.fluid_start();
        assert!(b.particles.pos[..fs].iter().all(|x| !b.solid.is_thin(x)));
    }

    #[test]
    fn floor_gets_exactly_four_layers_under_fluid() {
        let scene = Scene::builtin("hydrostatic").unwrap();
        let b = build::<2>(&scene).unwrap();
        let l0 = scene.particle_spacing;
        // Column at x = 0.18 under the fluid: layers at -0.5, -1.5, -2.5, -3.5 l0.
        let mut ys: Vec<f64> = b.particles.pos[..b.particles.fluid_start()]
            .iter()
            .filter(|x| (x[0] - 0.186).abs() < 0.5 * l0 && x[1] < 0.0)
            .map(|x| x[1] / l0)
            .collect();
        ys.sort_by(f64::total_cmp);
        assert_eq!(ys.len(), 4, "{ys:?}");
        assert!((ys[0] + 3.5).abs() < 1e-9 && (ys[3] + 0.5).abs() < 1e-9);
    }
}
