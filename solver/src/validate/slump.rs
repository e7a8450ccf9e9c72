//! Arrest of a 2D yield-stress slump (physics.md 3.4): the `slump` scene's
//! 0.10 x 0.50 m column (A = 0.05 m2 per unit depth) on a no-slip floor.
//! Lubrication theory: it stops at
//! x_f = (3A/2)^(2/3) (rho g / (2 tau_y))^(1/3) with the profile
//! h = sqrt(2 tau_y (x_f - x)/(rho g)).
//!
//! The theory's back boundary is a plane of symmetry (no shear stress). The
//! built-in scene has a no-slip back wall instead, which holds concrete: at
//! 5 mm a film stood 0.47 m high on it after 6 s (a layer of
//! `tau_y / (rho g)` = 4.4 mm can hang on a no-slip wall for ever), and the
//! run-out was 20 % short. So the case runs the mirrored column (0.20 m wide,
//! centred on x = 0, fronts at both ends) on the mirrored floor, with no back
//! wall: the symmetry plane is exact. At 10 mm and beta 0.001 after 20 s that
//! gave 0.823 m against the back-wall scene's 0.774 m. At 5 mm the mirrored
//! column blew up at 0.13 s until particle shifting came in (the lattice at
//! the bottom of the centre line stretched sideways, solver/tests/hard_cases.rs
//! `mirrored_slump_at_5_mm_stays_finite`); a row that blows up reports it
//! (escaped particles) rather than being left out.
//!
//! The stop rule of the seed rarely fires here (the bi-viscous "unyielded"
//! material creeps), so every run ends at a fixed simulated time (`END_TIME`),
//! and the run-out is the flow distance (of the +x front from the centre) then.
//! The front speed at the end is reported so the reader sees how far from
//! arrest the run still is.
//!
//! Error: |run-out - x_f| / x_f. `profile_error` is the relative L2 error of the
//! heights against the arrest shape measured back from the simulated front, on
//! the thin part of the deposit (0.3 x_f_sim <= x <= x_f_sim - 2 l0).
//!
//! The theory itself is not at its arrest shape by `END_TIME`. Its own
//! dynamics (the shallow-layer model of [`super::lubrication`]) approach the
//! arrest as 1/t: handed the run's deposit at 2 s (10 mm, beta 0.001), that
//! model's front is at 0.7825 / 0.8075 / 0.8275 / 0.835 / 0.8475 / 0.855 /
//! 0.860 m at 5 / 10 / 20 / 30 / 60 / 120 / 300 s (2.5 mm cells, ninth
//! session; a numpy prototype on 5 mm cells gave the same within 5 mm, and
//! 0.820 m at 20 s when handed the deposit at 5 s instead), against 0.859 m
//! at arrest. So at 20 s the exact Bingham model is still about 4 % short,
//! and a run that followed it exactly would show a 4 % `error`. Its late
//! motion is a yielded layer only `Y` = 3-4 mm thick under a pseudo-plug (at
//! 30 s), thinner than the spacings run here. Each row therefore also reports
//! `run_out_lubrication_m`, where that model (started from the row's own
//! deposit at [`LUBRICATION_START`], scaled to the released area) is at the
//! row's end time, and `error_vs_lubrication`, the run-out's distance from it.
//! The judged `error` stays the issue's: against the arrest run-out. At the
//! 60 s end (ninth session, unyielded particles not shifting) the beta 0.001
//! rows are 0.6 / 1.1 / 3.3 % from that model at 5 / 10 / 20 mm (0.01-0.19 %
//! while they still shifted), beta 0.005 is 0.3 % from it, and the seed's beta
//! 0.02 has crept 3.4-5.6 % past it (3-9 % before).

use super::{Meter, Row};
use crate::{RheologyModel, Scene, Simulation};

/// Fixed end of every slump run (s). The arrest is approached as 1/t (module
/// doc): the shallow-layer model handed the 10 mm, beta 0.001 deposit at 2 s
/// is 3.7 % short of the arrest run-out at 20 s (the end time until the eighth
/// session), 1.4 % at 60 s and 0.5 % at 120 s, and that run creeps on with it
/// (run-out 0.806 / 0.817 / 0.838 / 0.859 m at 20 / 30 / 60 / 120 s, against
/// 0.859 m; ninth session). 60 s brings the comparison within 2 % of the
/// theory's own arrest at half the cost of 120 s.
pub const END_TIME: f64 = 60.0;
/// Quick end time (s).
pub const QUICK_END_TIME: f64 = 4.0;
/// When the run's profile is handed to the shallow-layer model
/// ([`super::lubrication`]), which then runs on to the end time (s). By 2 s
/// the collapse is over: at 10 mm and beta 0.001 the deposit is 0.084 m high
/// and 0.74 m long and its front moves at 1-2 cm/s (0.739 m at 2 s, 0.774 m
/// at 5 s), a Reynolds number `rho U h / eta` of 0.05-0.07.
pub const LUBRICATION_START: f64 = 2.0;
/// Cell width of the shallow-layer model (m): its front is known to this.
pub const LUBRICATION_DX: f64 = 2.5e-3;

/// One slump run: spacing, beta, model.
#[derive(Debug, Clone, Copy)]
pub struct Variant {
    pub spacing: f64,
    pub beta: f64,
    pub model: RheologyModel,
}

const fn bingham(spacing: f64, beta: f64) -> Variant {
    Variant {
        spacing,
        beta,
        model: RheologyModel::Bingham,
    }
}

/// Full run: beta 0.02 and 0.001 at three spacings, beta 0.005 and Papanastasiou
/// (m = 100 s, the default) at the middle one.
pub const FULL: &[Variant] = &[
    bingham(0.02, 0.02),
    bingham(0.01, 0.02),
    bingham(0.005, 0.02),
    bingham(0.01, 0.005),
    bingham(0.02, 0.001),
    bingham(0.01, 0.001),
    bingham(0.005, 0.001),
    Variant {
        spacing: 0.01,
        beta: 0.02,
        model: RheologyModel::Papanastasiou,
    },
];
/// Quick: the coarse spacing at the seed's beta and at the smallest beta.
pub const QUICK: &[Variant] = &[bingham(0.02, 0.02), bingham(0.02, 0.001)];
/// Issue threshold on the run-out, at the smallest beta.
pub const THRESHOLD: f64 = 0.05;
/// Quick threshold at l0 = 20 mm (4 s): a regression bound, not an accuracy
/// claim. Measured 14.2 % on the mirrored column before particle shifting
/// (run-out 0.738 m), 5.05 % with it (the default C = 0.3).
pub const QUICK_THRESHOLD: f64 = 0.10;

/// Height (m) of the arrest shape at `distance` (m) back from its front
/// (physics.md 3.4): `sqrt(2 tau (x_f - x) / (rho g))`.
pub fn arrest_height(distance: f64, rho: f64, g: f64, tau: f64) -> f64 {
    (2.0 * tau * distance / (rho * g)).sqrt()
}

/// Theoretical arrest run-out (m) of a release of area `a` (m2).
pub fn arrest_runout(a: f64, rho: f64, g: f64, tau: f64) -> f64 {
    (1.5 * a).powf(2.0 / 3.0) * (rho * g / (2.0 * tau)).powf(1.0 / 3.0)
}

pub fn run(quick: bool, emit: &mut dyn FnMut(Row)) -> Result<(), String> {
    let (list, t_end) = if quick {
        (QUICK, QUICK_END_TIME)
    } else {
        (FULL, END_TIME)
    };
    let bingham_runs = || list.iter().filter(|v| v.model == RheologyModel::Bingham);
    let beta_min = bingham_runs().map(|v| v.beta).fold(f64::INFINITY, f64::min);
    let finest = bingham_runs()
        .filter(|v| v.beta == beta_min)
        .map(|v| v.spacing)
        .fold(f64::INFINITY, f64::min);
    for v in list {
        let mut row = one(*v, t_end)?;
        let e = row.error.unwrap_or(f64::NAN);
        let binding =
            v.model == RheologyModel::Bingham && v.beta == beta_min && v.spacing == finest;
        if quick {
            if binding {
                row.judge(e, QUICK_THRESHOLD);
                row.note = "quick bound at the coarse resolution, smallest beta".into();
            } else {
                row.note = "no threshold (it binds at the smallest beta, finest spacing)".into();
            }
        } else if binding {
            row.judge(e, THRESHOLD);
            row.note = "issue threshold, smallest beta, finest spacing".into();
        } else {
            row.threshold = Some(THRESHOLD);
            row.note = "threshold binds at the smallest beta, finest spacing only".into();
        }
        emit(row);
    }
    Ok(())
}

/// The built-in `slump` mirrored about its back wall (x = 0): the column
/// becomes `[-w, w]`, the floor and the end wall are mirrored, the back wall
/// goes. Everything else (material, time, observation from x = 0) is kept.
pub fn symmetric_slump() -> Result<Scene, String> {
    let mut scene = Scene::builtin("slump").ok_or("no built-in scene")?;
    let mirror = |min: &[f64], max: &[f64]| -> (Vec<f64>, Vec<f64>) {
        let mut a = min.to_vec();
        let mut b = max.to_vec();
        a[0] = -max[0];
        b[0] = -min[0];
        (a, b)
    };
    let mut walls = Vec::new();
    for w in &scene.walls {
        if let crate::scene::Solid::Box { min, max } = w {
            if max[0] <= 0.0 {
                continue; // the back wall
            }
            let (a, b) = mirror(min, max);
            walls.push(w.clone());
            walls.push(crate::scene::Solid::Box { min: a, max: b });
        } else {
            return Err("the slump scene has a wall that is not a box".into());
        }
    }
    scene.walls = walls;
    for f in &mut scene.fluid {
        f.min[0] = -f.max[0];
    }
    scene.validate().map_err(|e| e.to_string())?;
    Ok(scene)
}

pub fn one(v: Variant, t_end: f64) -> Result<Row, String> {
    let mut scene = symmetric_slump()?;
    scene.particle_spacing = v.spacing;
    scene.material.beta = v.beta;
    scene.material.model = v.model;
    scene.time.end_time = t_end;
    let l0 = v.spacing;
    let rho = scene.material.density;
    let tau = scene.material.yield_stress;
    let g = -scene.gravity[1];
    // the release area of one half (x >= 0), as the theory has it
    let area: f64 = scene
        .fluid
        .iter()
        .map(|b| b.max[0] * (b.max[1] - b.min[1]))
        .sum();
    let x_theory = arrest_runout(area, rho, g, tau);
    let mut row = Row::new("slump-arrest", &scene);
    row.model = Some(
        match v.model {
            RheologyModel::Papanastasiou => "papanastasiou",
            _ => "bingham",
        }
        .into(),
    );
    if v.model == RheologyModel::Papanastasiou {
        row.put("papanastasiou_m_s", scene.material.papanastasiou_m);
    } else {
        row.beta = Some(v.beta);
    }
    let mut meter = Meter::start();
    let mut sim = Simulation::from_scene(&scene).map_err(|e| e.to_string())?;
    let mut at_half = None;
    let mut handed_over = None;
    while sim.time() < t_end - 1e-9 {
        meter.step(&mut sim)?;
        if at_half.is_none() && sim.time() >= 0.5 * t_end {
            at_half = Some(sim.observables().flow_distance_m);
        }
        if handed_over.is_none() && sim.time() >= LUBRICATION_START {
            handed_over = Some((sim.time(), shallow_model(&sim, area, x_theory)?));
        }
    }
    meter.finish(&sim, &mut row);
    let o = sim.observables();
    let x_f = o.flow_distance_m;
    if let Some((t0, (mut model, scale))) = handed_over {
        model.advance(sim.time() - t0)?;
        let x_l = model.front();
        row.put("lubrication_start_s", t0);
        row.put("lubrication_area_scale", scale);
        row.put("run_out_lubrication_m", x_l);
        row.put("error_vs_lubrication", (x_f - x_l).abs() / x_l);
    }
    // Profile on the thin part of the deposit, measured back from the front.
    let probes: Vec<f64> = {
        let (lo, hi) = (0.3 * x_f, x_f - 2.0 * l0);
        let n = ((hi - lo) / l0).floor().max(0.0) as usize;
        (0..=n).map(|k| lo + k as f64 * l0).collect()
    };
    let hs = sim.heights_at(&probes);
    let (mut num, mut den) = (0.0, 0.0);
    for (x, h) in probes.iter().zip(&hs) {
        let exact = arrest_height(x_f - x, rho, g, tau);
        num += (h - exact).powi(2);
        den += exact.powi(2);
    }
    row.error = Some((x_f - x_theory).abs() / x_theory);
    row.put("run_out_m", x_f);
    row.put("run_out_theory_m", x_theory);
    row.put("run_out_signed_error", (x_f - x_theory) / x_theory);
    row.put_opt("profile_error", (den > 0.0).then(|| (num / den).sqrt()));
    row.put("max_height_m", sim.heights_at(&[0.5 * l0])[0]);
    row.put_opt("run_out_at_half_time_m", at_half);
    row.put("front_velocity_end_m_s", o.front_velocity_m_s);
    row.put("unyielded_fraction_end", o.unyielded_fraction);
    row.put_opt("stop_time_s", o.stop_time_s);
    Ok(row)
}

/// The run's deposit (x >= 0) as a shallow-layer model: heights sampled
/// every spacing out to a spacing past the front, scaled to the release
/// `area`, on cells of [`LUBRICATION_DX`] out to 1.5 times the arrest
/// run-out `x_theory`. Returns the model and the scale.
fn shallow_model(
    sim: &Simulation,
    area: f64,
    x_theory: f64,
) -> Result<(super::lubrication::Slump, f64), String> {
    let scene = sim.scene();
    let l0 = scene.particle_spacing;
    let front = sim.observables().flow_distance_m;
    let n = ((front / l0).ceil() as usize + 1).min(1_000_000);
    let xs: Vec<f64> = (0..=n).map(|k| k as f64 * l0).collect();
    let hs = sim.heights_at(&xs);
    let (cells, scale) = super::lubrication::cells_from_profile(
        &xs,
        &hs,
        LUBRICATION_DX,
        1.5 * x_theory.max(front),
        area,
    )?;
    let m = &scene.material;
    let model = super::lubrication::Slump::new(
        LUBRICATION_DX,
        cells,
        m.density,
        -scene.gravity[1],
        m.plastic_viscosity,
        m.yield_stress,
    )?;
    Ok((model, scale))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The mirrored slump has no back wall, a column centred on x = 0 of twice
    /// the width, and the floor and the end wall on both sides.
    #[test]
    fn symmetric_slump_mirrors_the_column_and_drops_the_back_wall() {
        let base = Scene::builtin("slump").unwrap();
        let sym = symmetric_slump().unwrap();
        assert_eq!(sym.fluid.len(), base.fluid.len());
        assert_eq!(sym.fluid[0].min[0], -base.fluid[0].max[0]);
        assert_eq!(sym.fluid[0].max[0], base.fluid[0].max[0]);
        let boxes: Vec<(Vec<f64>, Vec<f64>)> = sym
            .walls
            .iter()
            .map(|w| match w {
                crate::scene::Solid::Box { min, max } => (min.clone(), max.clone()),
                _ => panic!("not a box"),
            })
            .collect();
        // no wall between the column's two halves
        assert!(boxes
            .iter()
            .all(|(a, b)| !(a[0] < 0.0 && b[0] > 0.0 && b[1] > 0.0)));
        // every wall has its mirror image
        for (a, b) in &boxes {
            assert!(boxes
                .iter()
                .any(|(c, d)| c[0] == -b[0] && d[0] == -a[0] && c[1] == a[1] && d[1] == b[1]));
        }
    }
}
