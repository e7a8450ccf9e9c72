//! Validation of a parsed scene: every check names the field it refuses.

use super::{FluidShape, Scene, Solid};
use crate::error::SceneError;
use crate::limits::{self, number};

type R = Result<(), SceneError>;

/// No scene may raise `solver.max_particles` beyond this (memory of ~1 KiB per
/// particle: 1e8 particles is ~100 GiB, far past this machine).
pub const MAX_PARTICLES_CEILING: u64 = 100_000_000;

fn finite(field: &str, v: f64) -> R {
    if v.is_finite() {
        Ok(())
    } else {
        Err(SceneError::invalid(
            field,
            format!("must be a finite number, got {v}"),
        ))
    }
}

fn positive(field: &str, v: f64) -> R {
    finite(field, v)?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(SceneError::invalid(
            field,
            format!("must be > 0, got {}", number(v)),
        ))
    }
}

fn non_negative(field: &str, v: f64) -> R {
    finite(field, v)?;
    if v >= 0.0 {
        Ok(())
    } else {
        Err(SceneError::invalid(
            field,
            format!("must be >= 0, got {}", number(v)),
        ))
    }
}

fn in_range(field: &str, v: f64, lo: f64, hi: f64) -> R {
    finite(field, v)?;
    if v >= lo && v <= hi {
        Ok(())
    } else {
        Err(SceneError::invalid(
            field,
            format!(
                "must lie in [{}, {}], got {}",
                number(lo),
                number(hi),
                number(v)
            ),
        ))
    }
}

fn vector(field: &str, v: &[f64], dim: usize) -> R {
    if v.len() != dim {
        return Err(SceneError::invalid(
            field,
            format!(
                "needs {dim} components (dimension = {dim}), got {}",
                v.len()
            ),
        ));
    }
    for (k, x) in v.iter().enumerate() {
        finite(&format!("{field}[{k}]"), *x)?;
    }
    Ok(())
}

fn boxed(field: &str, min: &[f64], max: &[f64], dim: usize) -> R {
    vector(&format!("{field}.min"), min, dim)?;
    vector(&format!("{field}.max"), max, dim)?;
    for k in 0..dim {
        if min[k] >= max[k] {
            return Err(SceneError::invalid(
                format!("{field}.max"),
                format!(
                    "component {k} must exceed min ({} >= {})",
                    number(min[k]),
                    number(max[k])
                ),
            ));
        }
    }
    Ok(())
}

/// Axis-aligned bounds of everything in the scene (walls, gates, fluid, inlet).
pub(crate) fn scene_bounds(scene: &Scene) -> (Vec<f64>, Vec<f64>) {
    let d = scene.dimension;
    let mut lo = vec![f64::INFINITY; d];
    let mut hi = vec![f64::NEG_INFINITY; d];
    let mut add = |p: &[f64], pad: f64| {
        for k in 0..d.min(p.len()) {
            lo[k] = lo[k].min(p[k] - pad);
            hi[k] = hi[k].max(p[k] + pad);
        }
    };
    for w in &scene.walls {
        match w {
            Solid::Box { min, max } => {
                add(min, 0.0);
                add(max, 0.0);
            }
            Solid::Polyline { points, thickness } => {
                for p in points {
                    add(p, thickness / 2.0);
                }
            }
            Solid::Cylinder { a, b, radius } => {
                add(a, *radius);
                add(b, *radius);
            }
        }
    }
    for g in &scene.gates {
        add(&g.min, 0.0);
        add(&g.max, 0.0);
    }
    for f in &scene.fluid {
        add(&f.min, 0.0);
        add(&f.max, 0.0);
    }
    for f in &scene.fluid_shapes {
        let (a, b, ra, rb) = f.axis();
        add(a, ra.max(rb));
        add(b, ra.max(rb));
    }
    if let Some(inlet) = &scene.inlet {
        add(&inlet.position, inlet.width / 2.0);
    }
    (lo, hi)
}

/// The bounding box of the walls, open upward: along the up axis it reaches at
/// least the top of the fluid and the inlet (concrete on a plate, or in a form
/// lower than its fill, has nothing above it). The flood fill of `setup` uses
/// the same box.
pub(crate) fn walls_box(s: &Scene) -> (Vec<f64>, Vec<f64>) {
    let walls_only = Scene {
        gates: Vec::new(),
        fluid: Vec::new(),
        fluid_shapes: Vec::new(),
        inlet: None,
        ..s.clone()
    };
    let (lo, mut hi) = scene_bounds(&walls_only);
    let (_, all_hi) = scene_bounds(s);
    let up = s.up_axis();
    if up < hi.len() {
        hi[up] = hi[up].max(all_hi[up]);
    }
    (lo, hi)
}

fn inside(field: &str, min: &[f64], max: &[f64], lo: &[f64], hi: &[f64]) -> R {
    for k in 0..lo.len() {
        if min[k] < lo[k] - 1e-12 || max[k] > hi[k] + 1e-12 {
            return Err(SceneError::invalid(
                field,
                "fluid lies outside the walls (beyond the bounding box of all walls)",
            ));
        }
    }
    Ok(())
}

pub(super) fn validate(s: &Scene) -> R {
    if s.name.trim().is_empty() {
        return Err(SceneError::invalid("name", "must not be empty"));
    }
    if s.dimension != 2 && s.dimension != 3 {
        return Err(SceneError::invalid(
            "dimension",
            format!("must be 2 or 3, got {}", s.dimension),
        ));
    }
    let d = s.dimension;
    positive("particle_spacing", s.particle_spacing)?;
    positive("out_of_plane_width", s.out_of_plane_width)?;

    let m = &s.material;
    for (range, v) in [
        (limits::DENSITY, m.density),
        (limits::YIELD_STRESS, m.yield_stress),
        (limits::PLASTIC_VISCOSITY, m.plastic_viscosity),
        (limits::BETA, m.beta),
        (limits::PAPANASTASIOU_M, m.papanastasiou_m),
        (limits::FLOW_INDEX, m.flow_index),
    ] {
        range
            .check(v)
            .map_err(|why| SceneError::invalid(format!("material.{}", range.name), why))?;
    }
    // Without a yield stress the law is the plain plastic viscosity
    // (`Rheology::herschel_bulkley_index`): an index other than 1 would be
    // ignored, the fluid silently Newtonian.
    if m.model == crate::rheology::RheologyModel::HerschelBulkley
        && m.flow_index != 1.0
        && !crate::rheology::Rheology::of(m).has_yield_stress()
    {
        return Err(SceneError::invalid(
            "material.flow_index",
            format!(
                "herschel-bulkley without a yield stress is the plain plastic viscosity here (a power \
                 law is not modelled), so flow_index = {} would be ignored: give \
                 material.yield_stress > 0, or flow_index = 1",
                number(m.flow_index)
            ),
        ));
    }

    vector("gravity", &s.gravity, d)?;
    let g = s.gravity.iter().map(|x| x * x).sum::<f64>().sqrt();
    if g > limits::MAX_GRAVITY {
        return Err(SceneError::invalid(
            "gravity",
            format!(
                "magnitude must be at most {} m/s2 (about 100 g), got {}",
                number(limits::MAX_GRAVITY),
                number(g)
            ),
        ));
    }

    for (i, w) in s.walls.iter().enumerate() {
        let f = format!("walls[{i}]");
        match w {
            Solid::Box { min, max } => boxed(&f, min, max, d)?,
            Solid::Polyline { points, thickness } => {
                if d != 2 {
                    return Err(SceneError::invalid(
                        &f,
                        "a polyline wall needs dimension = 2",
                    ));
                }
                if points.len() < 2 {
                    return Err(SceneError::invalid(
                        format!("{f}.points"),
                        "needs at least 2 points",
                    ));
                }
                for (k, p) in points.iter().enumerate() {
                    vector(&format!("{f}.points[{k}]"), p, d)?;
                }
                positive(&format!("{f}.thickness"), *thickness)?;
            }
            Solid::Cylinder { a, b, radius } => {
                if d != 3 {
                    return Err(SceneError::invalid(
                        &f,
                        "a cylinder wall needs dimension = 3",
                    ));
                }
                vector(&format!("{f}.a"), a, d)?;
                vector(&format!("{f}.b"), b, d)?;
                positive(&format!("{f}.radius"), *radius)?;
                let len: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
                if len <= 0.0 {
                    return Err(SceneError::invalid(format!("{f}.b"), "must differ from a"));
                }
            }
        }
    }
    for (i, g) in s.gates.iter().enumerate() {
        let f = format!("gates[{i}]");
        boxed(&f, &g.min, &g.max, d)?;
        non_negative(&format!("{f}.open_time"), g.open_time)?;
    }
    for (i, b) in s.fluid.iter().enumerate() {
        boxed(&format!("fluid[{i}]"), &b.min, &b.max, d)?;
    }
    for (i, f) in s.fluid_shapes.iter().enumerate() {
        fluid_shape(&format!("fluid_shapes[{i}]"), f, d, s.particle_spacing)?;
    }
    if let Some(inlet) = &s.inlet {
        vector("inlet.position", &inlet.position, d)?;
        vector("inlet.direction", &inlet.direction, d)?;
        let norm: f64 = inlet.direction.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm <= 0.0 {
            return Err(SceneError::invalid(
                "inlet.direction",
                "must not be the zero vector",
            ));
        }
        positive("inlet.width", inlet.width)?;
        if inlet.width < s.particle_spacing {
            return Err(SceneError::invalid(
                "inlet.width",
                format!(
                    "must be at least one particle spacing ({} m), got {}",
                    number(s.particle_spacing),
                    number(inlet.width)
                ),
            ));
        }
        non_negative("inlet.rate", inlet.rate)?;
        let mut last = f64::NEG_INFINITY;
        for (k, [t, q]) in inlet.schedule.iter().enumerate() {
            non_negative(&format!("inlet.schedule[{k}][0]"), *t)?;
            non_negative(&format!("inlet.schedule[{k}][1]"), *q)?;
            if *t < last {
                return Err(SceneError::invalid(
                    format!("inlet.schedule[{k}][0]"),
                    "times must not decrease",
                ));
            }
            last = *t;
        }
    }
    if s.fluid.is_empty() && s.fluid_shapes.is_empty() && s.inlet.is_none() {
        return Err(SceneError::invalid(
            "fluid",
            "the scene has no fluid block and no inlet",
        ));
    }

    let t = &s.time;
    positive("time.end_time", t.end_time)?;
    if let Some(dt) = t.dt {
        positive("time.dt", dt)?;
    }
    in_range("time.courant", t.courant, 1e-6, 1.0)?;
    positive("time.max_dt", t.max_dt)?;
    in_range("time.wave_courant", t.wave_courant, 0.0, 1.0)?;
    in_range("time.stop_fraction", t.stop_fraction, 1e-6, 1.0)?;
    non_negative("time.stop_min_time", t.stop_min_time)?;

    let o = &s.observe;
    if o.axis >= d {
        return Err(SceneError::invalid(
            "observe.axis",
            format!("must be < dimension ({d}), got {}", o.axis),
        ));
    }
    finite("observe.origin", o.origin)?;
    for (k, x) in o.arrival_distances.iter().enumerate() {
        non_negative(&format!("observe.arrival_distances[{k}]"), *x)?;
    }
    for (k, x) in o.height_probes.iter().enumerate() {
        finite(&format!("observe.height_probes[{k}]"), *x)?;
    }
    for (k, p) in o.tracers.iter().enumerate() {
        vector(&format!("observe.tracers[{k}]"), p, d)?;
    }
    if let Some(c) = &o.spread_center {
        vector("observe.spread_center", c, d)?;
    }
    for (k, x) in o.spread_arrival_diameters.iter().enumerate() {
        positive(&format!("observe.spread_arrival_diameters[{k}]"), *x)?;
    }
    if !o.spread_arrival_diameters.is_empty() && o.spread_center.is_none() {
        return Err(SceneError::invalid(
            "observe.spread_arrival_diameters",
            "needs observe.spread_center (the axis the spread is measured about)",
        ));
    }

    let v = &s.solver;
    in_range("solver.re_number_density", v.re_number_density, 1.2, 6.0)?;
    in_range("solver.re_laplacian", v.re_laplacian, 1.2, 6.0)?;
    in_range("solver.gamma", v.gamma, 0.0, 1.0)?;
    non_negative("solver.compressibility", v.compressibility)?;
    if let Some(b) = v.surface_threshold {
        in_range("solver.surface_threshold", b, 0.1, 1.0)?;
    }
    if let Some(hi) = v.surface_ramp {
        let lo = s.surface_threshold();
        in_range("solver.surface_ramp", hi, lo, 1.0)?;
        if hi <= lo {
            return Err(SceneError::invalid(
                "solver.surface_ramp",
                format!("must exceed the surface threshold {lo}, got {hi}"),
            ));
        }
    }
    in_range("solver.ppe_tolerance", v.ppe_tolerance, 1e-14, 0.1)?;
    in_range("solver.particle_shifting", v.particle_shifting, 0.0, 10.0)?;
    in_range(
        "solver.viscosity_tolerance",
        v.viscosity_tolerance,
        1e-14,
        0.1,
    )?;
    if v.wall_layers == 0 || v.wall_layers > 8 {
        return Err(SceneError::invalid(
            "solver.wall_layers",
            "must lie in 1..=8",
        ));
    }
    if v.dummy_layers > 8 {
        return Err(SceneError::invalid(
            "solver.dummy_layers",
            "must lie in 0..=8",
        ));
    }
    let re_max = v.re_number_density.max(v.re_laplacian);
    if ((v.wall_layers + v.dummy_layers) as f64) < re_max.floor() {
        return Err(SceneError::invalid(
            "solver.dummy_layers",
            format!(
                "wall + dummy layers ({}) must cover the effective radius ({re_max} l0)",
                v.wall_layers + v.dummy_layers
            ),
        ));
    }
    in_range("solver.collision_distance", v.collision_distance, 0.0, 1.0)?;
    in_range("solver.restitution", v.restitution, 0.0, 1.0)?;
    non_negative("solver.sleep_speed", v.sleep_speed)?;
    if v.sleep_steps == 0 || v.sleep_steps > crate::sleep::MAX_SLEEP_STEPS {
        return Err(SceneError::invalid(
            "solver.sleep_steps",
            format!(
                "must lie in 1..={}, got {}",
                crate::sleep::MAX_SLEEP_STEPS,
                v.sleep_steps
            ),
        ));
    }
    if v.max_particles == 0 || v.max_particles > MAX_PARTICLES_CEILING {
        return Err(SceneError::invalid(
            "solver.max_particles",
            format!(
                "must lie in 1..={MAX_PARTICLES_CEILING}, got {}",
                v.max_particles
            ),
        ));
    }

    // Size check before anything is allocated: lattice points of the bounding box.
    let (lo, hi) = scene_bounds(s);
    let pad = (v.wall_layers + v.dummy_layers) as f64 * s.particle_spacing;
    let mut points = 1.0f64;
    for k in 0..d {
        let n = ((hi[k] - lo[k]) + 2.0 * pad) / s.particle_spacing + 1.0;
        if !n.is_finite() {
            return Err(SceneError::invalid(
                "particle_spacing",
                "the scene extent is not finite",
            ));
        }
        points *= n;
    }
    let limit = v.max_particles as f64 * 8.0;
    if points > limit {
        return Err(SceneError::invalid(
            "particle_spacing",
            format!(
                "{} m would need about {points:.3e} lattice points in the scene's bounding box \
                 (limit {limit:.3e} = 8 x solver.max_particles); use a coarser spacing",
                number(s.particle_spacing)
            ),
        ));
    }

    // After the size check: at an absurd spacing the nozzle's site count saturates.
    if let (Some(inlet), Some(max_rate)) = (&s.inlet, s.max_pour_rate()) {
        let at_most = |field: &str, q: f64| {
            limits::check_pour_rate(q, max_rate).map_err(|why| SceneError::invalid(field, why))
        };
        at_most("inlet.rate", inlet.rate)?;
        for (k, [_, q]) in inlet.schedule.iter().enumerate() {
            at_most(&format!("inlet.schedule[{k}][1]"), *q)?;
        }
    }

    if !s.walls.is_empty() {
        let (wl, wh) = walls_box(s);
        for (i, f) in s.fluid.iter().enumerate() {
            inside(&format!("fluid[{i}]"), &f.min, &f.max, &wl, &wh)?;
        }
        for (i, f) in s.fluid_shapes.iter().enumerate() {
            let (a, b, ra, rb) = f.axis();
            let r = ra.max(rb);
            let min: Vec<f64> = a.iter().zip(b).map(|(x, y)| x.min(*y) - r).collect();
            let max: Vec<f64> = a.iter().zip(b).map(|(x, y)| x.max(*y) + r).collect();
            inside(&format!("fluid_shapes[{i}]"), &min, &max, &wl, &wh)?;
        }
        if let Some(inlet) = &s.inlet {
            for k in 0..d {
                if inlet.position[k] < wl[k] || inlet.position[k] > wh[k] {
                    return Err(SceneError::invalid(
                        "inlet.position",
                        "lies outside the walls (beyond the bounding box of all walls)",
                    ));
                }
            }
        }
    }
    Ok(())
}

/// A cylinder or frustum of fluid: finite end points that differ, radii > 0
/// (a frustum may come to a point at one end: one radius 0, not both), and at
/// least one spacing across somewhere, or it holds no particle.
fn fluid_shape(f: &str, shape: &FluidShape, d: usize, l0: f64) -> R {
    match shape {
        FluidShape::Cylinder { a, b, radius } => {
            vector(&format!("{f}.a"), a, d)?;
            vector(&format!("{f}.b"), b, d)?;
            positive(&format!("{f}.radius"), *radius)?;
        }
        FluidShape::Frustum {
            a,
            b,
            radius_a,
            radius_b,
        } => {
            vector(&format!("{f}.a"), a, d)?;
            vector(&format!("{f}.b"), b, d)?;
            non_negative(&format!("{f}.radius_a"), *radius_a)?;
            non_negative(&format!("{f}.radius_b"), *radius_b)?;
            if radius_a.max(*radius_b) <= 0.0 {
                return Err(SceneError::invalid(
                    format!("{f}.radius_b"),
                    "radius_a and radius_b must not both be 0",
                ));
            }
        }
    }
    let (a, b, ra, rb) = shape.axis();
    let len: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
    if len <= 0.0 {
        return Err(SceneError::invalid(format!("{f}.b"), "must differ from a"));
    }
    if 2.0 * ra.max(rb) < l0 || len.sqrt() < l0 {
        return Err(SceneError::invalid(
            f,
            format!("is thinner than one particle spacing ({l0} m): it would hold no particle"),
        ));
    }
    Ok(())
}
