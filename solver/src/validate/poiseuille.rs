//! Bingham plane Poiseuille flow (physics.md 3.3) without periodic boundaries:
//! a long, thin layer of concrete on a no-slip floor under gravity tilted by an
//! angle theta (an inclined film). By symmetry the plane Poiseuille flow in a
//! slit |y| <= H driven by a body force G is the film 0 <= y <= H with a
//! stress-free surface on the centre line, so away from the layer's two ends
//! the flow is the analytic Bingham profile (Bird, Dai & Yarusso 1983, Rev.
//! Chem. Eng. 1) with G = rho g sin(theta) and s the distance from the surface:
//!
//! `u(s) = G/(2 eta) ((H - y0)^2 - (s - y0)^2)` for `y0 <= s <= H`, the plug
//! `u = G (H - y0)^2 / (2 eta)` for `s < y0`, plug thickness `y0 = tau_y / G`.
//!
//! Why not the periodic channel the issue names: the solver has no periodic
//! boundaries, and a column falling down a vertical slit (tried first) tore
//! apart, because MPS pressure cannot pull (negative pressures are clipped) and a
//! falling column carries no pressure; the film carries its hydrostatic
//! pressure rho g cos(theta) (H - y) and stays whole. The MPS free surface only
//! approximates the zero-stress condition: that is part of what is measured.
//!
//! Measured on the middle third of the layer at the end: per row of particles
//! (bins of one spacing above the floor) the mean speed along the slope.
//! Error: relative L2 error of that profile against `u(s)` for the layer's
//! thickness there at the end (`middle_thickness`, from the particle count).
//! The finite layer thins while it flows: by 0.1-0.7 % of H at 5 and 2.5 mm
//! at 0.5 s (none at 10 mm), which alone slows the plug by 0.4-2.1 %. Against
//! the initial H (`profile_error_initial_thickness`, reported beside it; the
//! measure until the tenth session) the film without shifting read 3.4 /
//! 2.5 / 2.7 % at 10 / 5 / 2.5 mm, as if it did not converge; against its own
//! thickness it reads 3.4 / 2.2 / 1.3 %, while the default shifting's 4.8 /
//! 2.3 / 3.0 % become 4.8 / 3.0 / 4.1 %: its plug runs 5 % fast on a layer
//! that should run 1.5 % slow, and the old measure let the two cancel.
//! Plug: the depth below the surface at which the shear rate of that mean
//! profile first exceeds
//! the bi-viscous threshold `pi_c` (linear between row interfaces), against `y0`,
//! in spacings; the thickness of the rows whose particles are mostly unyielded
//! (the seed's per-particle flag) is reported beside it. Both find the plug
//! eroded from below (at l0 = 5 mm: 4.7 mm from the profile, 0 from the flags,
//! against 15 mm). At 5 mm the lower plug rows' shear rates lie within 10 %
//! of their median (`examples/film_probe.rs`): they really shear, at 4-8 times
//! `pi_c`; the top rows scatter more (shifting, below).
//!
//! The mechanism (`examples/film_probe.rs`, `PBETA`, `PSHIFT`): the yield test
//! cannot see a jump in the shear rate that is finer than its stencil. One
//! spacing below the yield surface the exact shear rate is already
//! `pi_c + G l0 / eta`; the particle gradient at the last plug row spans that
//! row and averages a part of it in, so that row tests yielded, softens to
//! `eta + tau_y / gdot` and really shears, and the row above it follows. What
//! sets the erosion is `lambda = G l0 / (eta pi_c) = l0 / (beta y0)`, the shear
//! rate gained over one spacing in units of the threshold: at 5 mm
//! (plug from the profile, particle shifting off / on for every particle, as
//! before unyielded particles stopped shifting)
//!
//! | beta | lambda | plug (theory 15 mm) |
//! |---|---:|---|
//! | 0.02 | 16.7 | 4.7 / 1.6 mm |
//! | 0.1 | 3.3 | 11.4 / 8.2 mm |
//! | 0.2 | 1.7 | 15.3 / 14.3 mm |
//!
//! and at 10 mm, shifting on, 8.2 mm at beta 0.2 (lambda 3.3), 14.5 mm at 0.35
//! (lambda 1.9). So the plug stays within a spacing of its place when
//! `lambda <~ 2`, i.e. `l0 <~ 2 beta y0`: 0.6 mm for this plug at the seed's
//! beta, if nothing else eroded it. Finer than the validation's spacings it
//! does not work out (`examples/film_at.rs`, docs/BENCH.md "Tenth session"):
//! at 1.25 mm with the default shifting the profile error is 10.8 % (9.15 %
//! against the initial H) and the plug is gone (the shifting of the yielded
//! rows stirs the plug, below); without shifting the error is 1.74 % (3.17 %)
//! and the unyielded rows are 10 mm thick, eroded from below over about
//! 5.5 mm (7.5 mm at 2.5 mm). The full run adds rows at beta `BETA_RESOLVED`
//! and without shifting to show both effects; the threshold binds on the
//! seed's beta with the default shifting.
//!
//! Particle shifting was the second cause, and at fine spacings the larger: it
//! moved a plug by `C |u| dt` per step although the plug does not deform
//! (the scale is not Galilean invariant), and the per-particle shear rates in
//! the plug scattered (p10-p90 0.27-2.6 1/s at 2.5 mm, beta 0.2, against
//! 0.14-0.29 without). So unyielded particles no longer shift (`shifting`
//! module). At 2.5 mm (plug from the profile, profile error against the
//! initial H, as measured then; against the layer's own thickness in brackets):
//!
//! | beta | every particle shifting | unyielded ones do not (default) | no shifting |
//! |---|---|---|---|
//! | 0.02 | 0.5 mm, 3.47 % | 2.6 mm, 3.02 % (4.06 %) | 8.1 mm, 2.71 % (1.31 %) |
//! | 0.2 | 2.3 mm, 4.87 % | 13.3 mm, 4.14 % (5.52 %) | 15.9 mm, 2.04 % (1.63 %) |
//!
//! (`concrete-mps validate bingham-poiseuille`, before and after the rule.)
//! The plug's own particles no longer move against each other; what is left
//! is the yielded rows' shifting next to it. Tried and not kept:
//! - a shift scale from the neighbours' relative speed (`max |u_j - u_i| dt`,
//!   zero in a rigid plug): at 2.5 mm plug 0.5 -> 8.0 mm, but the profile
//!   error 3.5 -> 4.8 %, the dam break 14.3 -> 17.5 %, the hydrostatic peak
//!   0.29 -> 0.33 m/s;
//! - carrying the velocity along the shift by its gradient (`u += grad u dr`,
//!   the Taylor correction of ISPH shifting, Xu et al. 2009, Lind et al.
//!   2012): at 5 mm the plug fell to 0.8 mm (beta
//!   0.02, from 1.6) and 9.8 mm (beta 0.2, from 14.3).
//!
//! Also tried at 5 mm, with the seed's beta and shifting: the pair viscosity
//! (the arithmetic instead of the harmonic mean doubled the plug to 9.5 mm;
//! not kept: the issue and the seed ask for the harmonic one, and it stiffened
//! the yielded rows), the radius of the velocity gradient (1.2 to 2.1 l0:
//! 3.9-6.1 mm), the Shepard smoothing (6.0 mm without), the trace of the
//! strain rate (deviatoric: unchanged).
//!
//! Below the yield threshold (`G H <= tau_y`) an ideal Bingham layer stays at
//! rest; the bi-viscous one creeps at most at `G H^2 / (2 eta_0)` (plug
//! viscosity `eta_0 = eta (1 + 1/beta)`). That case reports the peak speed of the
//! middle of the layer against that creep bound and against the Newtonian speed
//! `G H^2 / (2 eta)` it would have without a yield stress.

use super::{Meter, Row};
use crate::{ParticleState, Scene, Simulation};

/// Half-width of the slit = thickness of the film (m).
pub const HALF_WIDTH: f64 = 0.05;
/// Length of the layer at t = 0 (m).
pub const LAYER_LENGTH: f64 = 1.0;
/// sin(theta) of the slope.
pub const SLOPE: f64 = 0.5;
/// Plastic viscosity (Pa s) and density (kg/m3) of the concrete.
pub const VISCOSITY: f64 = 50.0;
pub const DENSITY: f64 = 2300.0;
pub const GRAVITY: f64 = 9.81;
/// Plug half-width of the flowing cases, as a fraction of H.
pub const PLUG_FRACTION: f64 = 0.3;
/// Yield stress of the resting case, in units of the wall stress G H.
pub const REST_YIELD_RATIO: f64 = 1.25;
/// Simulated time of every run (s): the spin-up time 4 H^2 / (pi^2 nu) is 0.05 s.
pub const END_TIME: f64 = 0.5;

/// Spacings of the flowing case, coarse to fine.
pub const FULL: &[f64] = &[0.01, 0.005, 0.0025];
pub const QUICK: &[f64] = &[0.01];
/// Issue threshold on the profile (finest spacing) and on the plug half-width.
pub const THRESHOLD: f64 = 0.03;
pub const PLUG_THRESHOLD_L0: f64 = 1.0;
/// beta of the full run's extra rows: large enough that the finer spacings
/// resolve the plug (`l0 / (beta y0)` = 3.3 / 1.7 / 0.8 at 10 / 5 / 2.5 mm).
pub const BETA_RESOLVED: f64 = 0.2;
/// Quick bound at l0 = 10 mm (a regression bound: measured 8.2 % with the
/// gravity-after split, 3.4 % with the incremental one, 4.8 % with particle
/// shifting at its default C = 0.3).
pub const QUICK_THRESHOLD: f64 = 0.06;
/// The resting case passes when the middle of the layer stays below this
/// fraction of the Newtonian speed (the yield stress holds it); the bi-viscous
/// creep bound is beta / (1 + beta) = 2 % of it at the seed's beta.
pub const REST_THRESHOLD: f64 = 0.10;

/// Driving body force along the slope (Pa/m).
pub fn body_force() -> f64 {
    DENSITY * GRAVITY * SLOPE
}

/// Analytic Bingham plane Poiseuille speed at distance `s` from the centre line.
pub fn bingham_speed(s: f64, h: f64, g: f64, eta: f64, tau: f64) -> f64 {
    let y0 = (tau / g).min(h);
    let s = s.abs().min(h);
    if s <= y0 {
        g * (h - y0).powi(2) / (2.0 * eta)
    } else {
        g / (2.0 * eta) * ((h - y0).powi(2) - (s - y0).powi(2))
    }
}

/// The film scene at spacing `l0` with yield stress `tau` and bi-viscosity `beta`.
pub fn scene(l0: f64, tau: f64, beta: f64) -> Result<Scene, String> {
    let cos = (1.0 - SLOPE * SLOPE).sqrt();
    let text = format!(
        r#"
name = "bingham-poiseuille"
description = "Concrete film on a no-slip floor under tilted gravity"
dimension = 2
particle_spacing = {l0}
out_of_plane_width = 1.0
gravity = [{gx}, {gy}]
[material]
model = "bingham"
density = {DENSITY}
yield_stress = {tau}
plastic_viscosity = {VISCOSITY}
beta = {beta}
# floor, and two end walls well clear of the layer (they bound the scene)
[[walls]]
shape = "box"
min = [-0.15, -0.1]
max = [{end}, 0.0]
[[walls]]
shape = "box"
min = [-0.15, -0.1]
max = [-0.1, 0.1]
[[walls]]
shape = "box"
min = [{end}, -0.1]
max = [{end2}, 0.1]
[[fluid]]
min = [0.0, 0.0]
max = [{LAYER_LENGTH}, {HALF_WIDTH}]
[time]
end_time = {END_TIME}
"#,
        gx = GRAVITY * SLOPE,
        gy = -GRAVITY * cos,
        end = LAYER_LENGTH + 0.2,
        end2 = LAYER_LENGTH + 0.25,
    );
    Scene::from_toml_str(&text).map_err(|e| e.to_string())
}

/// Per-row mean speed along the slope (rows of one spacing from the floor up)
/// and unyielded share over the middle third of the layer, and the layer's
/// thickness there ([`middle_thickness`]).
struct Profile {
    thickness: f64,
    speed: Vec<f64>,
    unyielded: Vec<f64>,
}

/// The fluid particles of the middle third of the layer, binned in rows of one
/// spacing above the floor (row 0 on the floor, the last under the surface).
pub fn middle_rows(sim: &Simulation, l0: f64) -> Vec<Vec<ParticleState>> {
    rows_of(sim.fluid_particles(), l0)
}

/// [`middle_rows`] of an already read particle list.
fn rows_of(particles: Vec<ParticleState>, l0: f64) -> Vec<Vec<ParticleState>> {
    let (x1, x2) = (LAYER_LENGTH / 3.0, 2.0 * LAYER_LENGTH / 3.0);
    let bins = ((HALF_WIDTH / l0).round() as usize).max(1);
    let mut rows = vec![Vec::new(); bins];
    for p in particles {
        if p.position[0] < x1 || p.position[0] > x2 {
            continue;
        }
        let k = (p.position[1] / l0).floor();
        if k >= 0.0 && k < bins as f64 {
            rows[k as usize].push(p);
        }
    }
    rows
}

/// Mean speed along the slope of each row of [`middle_rows`] (NaN for an empty row).
pub fn row_speeds(rows: &[Vec<ParticleState>]) -> Vec<f64> {
    row_means(rows, |p| p.velocity[0])
}

fn row_means(rows: &[Vec<ParticleState>], f: impl Fn(&ParticleState) -> f64) -> Vec<f64> {
    rows.iter()
        .map(|r| {
            if r.is_empty() {
                f64::NAN
            } else {
                r.iter().map(&f).sum::<f64>() / r.len() as f64
            }
        })
        .collect()
}

/// Thickness of the layer over the middle third (m), from its volume: the
/// particles in `columns` bins one spacing wide from `LAYER_LENGTH / 3` on,
/// each carrying the area `l0^2` the PPE holds it to (`n* = n0`), over the
/// bins' length. At t = 0 every bin holds one lattice column, so this is
/// `HALF_WIDTH` exactly; the top particles' height would read the free
/// surface's own settling (a fraction of `l0`) as thinning. The finite layer
/// does thin while it flows (the module doc), and the analytic profile of the
/// thinner layer is the one it must match.
pub fn middle_thickness(sim: &Simulation, l0: f64) -> f64 {
    thickness_of(&sim.fluid_particles(), l0)
}

/// [`middle_thickness`] of an already read particle list.
fn thickness_of(particles: &[ParticleState], l0: f64) -> f64 {
    let x1 = LAYER_LENGTH / 3.0;
    let columns = ((LAYER_LENGTH / 3.0 / l0).round()).max(1.0);
    let x2 = x1 + columns * l0;
    let count = particles
        .iter()
        .filter(|p| (x1..x2).contains(&p.position[0]))
        .count();
    count as f64 * l0 / columns
}

/// The profile and thickness of the middle third, from one read of the particles.
fn middle_profile(sim: &Simulation, l0: f64) -> Profile {
    let particles = sim.fluid_particles();
    let thickness = thickness_of(&particles, l0);
    let rows = rows_of(particles, l0);
    Profile {
        thickness,
        speed: row_speeds(&rows),
        unyielded: row_means(&rows, |p| if p.unyielded { 1.0 } else { 0.0 }),
    }
}

pub fn run(quick: bool, emit: &mut dyn FnMut(Row)) -> Result<(), String> {
    let list = if quick { QUICK } else { FULL };
    let finest = list.iter().copied().fold(f64::INFINITY, f64::min);
    for &l0 in list {
        let mut row = flowing(l0, 0.02)?;
        let e = row.error.unwrap_or(f64::NAN);
        let plug_ok = row.get("plug_thickness_error_l0").unwrap_or(f64::NAN) < PLUG_THRESHOLD_L0;
        if quick {
            row.judge(e, QUICK_THRESHOLD);
            row.note = "quick bound at the coarse resolution".into();
        } else if l0 == finest {
            row.judge(e, THRESHOLD);
            row.passed = row.passed.map(|p| p && plug_ok);
            row.note = "issue threshold (profile < 3 %, plug within 1 l0), finest spacing".into();
        } else {
            row.threshold = Some(THRESHOLD);
            row.note = "threshold binds at the finest spacing only".into();
        }
        emit(row);
    }
    if !quick {
        // what the plug and the profile cost: beta (the plug's resolution) and
        // particle shifting (its noise), each alone and both
        for (beta, shifting) in [
            (BETA_RESOLVED, None),
            (0.02, Some(0.0)),
            (BETA_RESOLVED, Some(0.0)),
        ] {
            for &l0 in list {
                let mut row = flowing_with(l0, beta, PLUG_FRACTION, shifting)?;
                row.threshold = Some(THRESHOLD);
                row.note = "study: the threshold binds on the seed's beta with shifting".into();
                emit(row);
            }
        }
    }
    emit(resting(list[0], 0.02)?);
    Ok(())
}

/// The flowing case (plug thickness 0.3 H) at spacing `l0`.
pub fn flowing(l0: f64, beta: f64) -> Result<Row, String> {
    flowing_with(l0, beta, PLUG_FRACTION, None)
}

/// A flowing case with plug thickness `plug_fraction` H (0 = Newtonian);
/// `shifting` replaces the scene's particle shifting coefficient.
pub fn flowing_with(
    l0: f64,
    beta: f64,
    plug_fraction: f64,
    shifting: Option<f64>,
) -> Result<Row, String> {
    let g = body_force();
    let tau = plug_fraction * g * HALF_WIDTH;
    let mut plug_before = None;
    let model = if shifting == Some(0.0) {
        "bingham, no shifting"
    } else {
        "bingham"
    };
    let (mut row, sim) = run_film(l0, tau, beta, shifting, model, |sim| {
        if plug_before.is_none() && sim.time() >= END_TIME - 0.1 {
            plug_before = Some(centre_speed(&middle_profile(sim, l0)));
        }
    })?;
    let prof = middle_profile(&sim, l0);
    // against the layer as it is, and against the initial thickness
    let error = profile_error(&prof.speed, prof.thickness, l0, tau);
    let error_initial = profile_error(&prof.speed, HALF_WIDTH, l0, tau);
    let y0 = tau / g;
    let rigid_rows = prof.unyielded.iter().filter(|f| **f >= 0.5).count();
    let plug_flags = rigid_rows as f64 * l0;
    let pi_c = beta * tau / VISCOSITY;
    let plug_sim = plug_from_profile(&prof.speed, l0, pi_c);
    let u_plug = centre_speed(&prof);
    row.error = Some(error);
    row.put("profile_error_initial_thickness", error_initial);
    row.put("layer_thickness_m", prof.thickness);
    row.put("yield_stress_pa", tau);
    row.put("plug_thickness_m", plug_sim);
    row.put("plug_thickness_theory_m", y0);
    row.put("plug_thickness_error_l0", (plug_sim - y0).abs() / l0);
    row.put("plug_thickness_unyielded_flags_m", plug_flags);
    row.put("plug_resolution_ratio", l0 / (beta * y0));
    row.put("plug_speed_m_s", u_plug);
    row.put(
        "plug_speed_theory_m_s",
        bingham_speed(0.0, HALF_WIDTH, g, VISCOSITY, tau),
    );
    row.put_opt(
        "plug_speed_change_last_0_1_s",
        plug_before.map(|b| (u_plug - b) / u_plug),
    );
    Ok(row)
}

/// Relative L2 error of the row speeds `speed` (bins of `l0` from the floor
/// up) against the analytic profile of a layer `thickness` thick with yield
/// stress `tau`; NaN where nothing compares.
fn profile_error(speed: &[f64], thickness: f64, l0: f64, tau: f64) -> f64 {
    let g = body_force();
    let (mut num, mut den) = (0.0, 0.0);
    for (k, u) in speed.iter().enumerate() {
        let s = thickness - (k as f64 + 0.5) * l0;
        let exact = bingham_speed(s, thickness, g, VISCOSITY, tau);
        if u.is_finite() {
            num += (u - exact).powi(2);
            den += exact.powi(2);
        }
    }
    if den > 0.0 {
        (num / den).sqrt()
    } else {
        f64::NAN
    }
}

/// Depth below the surface (m) of the plug of a mean speed profile `speed`
/// (bins of `l0` from the floor up, the last one under the surface): where the
/// profile's shear rate `|du/ds|`, taken between neighbouring rows and zero at
/// the stress-free surface, first exceeds `pi_c`, interpolated linearly between
/// row interfaces. The whole layer when it never does.
pub fn plug_from_profile(speed: &[f64], l0: f64, pi_c: f64) -> f64 {
    let (mut s_prev, mut rate_prev) = (0.0, 0.0);
    for k in (1..speed.len()).rev() {
        let s = (speed.len() - k) as f64 * l0;
        let rate = ((speed[k] - speed[k - 1]) / l0).abs();
        if !rate.is_finite() {
            break;
        }
        if rate > pi_c {
            return s_prev + (s - s_prev) * (pi_c - rate_prev) / (rate - rate_prev);
        }
        (s_prev, rate_prev) = (s, rate);
    }
    speed.len() as f64 * l0
}

/// Run the film at spacing `l0` with yield stress `tau` to `END_TIME`, calling
/// `each_step` after every step; the row carries the cost and `model`, `beta`.
fn run_film(
    l0: f64,
    tau: f64,
    beta: f64,
    shifting: Option<f64>,
    model: &str,
    mut each_step: impl FnMut(&Simulation),
) -> Result<(Row, Simulation), String> {
    let mut sc = scene(l0, tau, beta)?;
    if let Some(c) = shifting {
        sc.solver.particle_shifting = c;
    }
    let mut row = Row::new("bingham-poiseuille", &sc);
    row.model = Some(model.into());
    row.beta = Some(beta);
    let mut meter = Meter::start();
    let mut sim = Simulation::from_scene(&sc).map_err(|e| e.to_string())?;
    while sim.time() < END_TIME - 1e-9 {
        meter.step(&mut sim)?;
        each_step(&sim);
    }
    meter.finish(&sim, &mut row);
    Ok((row, sim))
}

/// Speed of the top row (the plug, next to the stress-free surface).
fn centre_speed(p: &Profile) -> f64 {
    p.speed.last().copied().unwrap_or(f64::NAN)
}

/// The resting case: tau_y = 1.25 G H. Error: peak speed of the middle of the
/// layer after 0.2 s, relative to the Newtonian speed; passes below
/// `REST_THRESHOLD`. The ratio to the bi-viscous creep bound is reported too.
pub fn resting(l0: f64, beta: f64) -> Result<Row, String> {
    let g = body_force();
    let tau = REST_YIELD_RATIO * g * HALF_WIDTH;
    let mut peak: f64 = 0.0;
    let (mut row, _) = run_film(l0, tau, beta, None, "bingham below yield", |sim| {
        if sim.time() >= 0.2 {
            // every step: the row speeds only, not the whole profile
            peak = peak.max(
                row_speeds(&middle_rows(sim, l0))
                    .iter()
                    .copied()
                    .filter(|u| u.is_finite())
                    .fold(0.0, f64::max),
            );
        }
    })?;
    let newtonian = g * HALF_WIDTH * HALF_WIDTH / (2.0 * VISCOSITY);
    let creep = newtonian * beta / (1.0 + beta);
    row.judge(peak / newtonian, REST_THRESHOLD);
    row.put("yield_stress_pa", tau);
    row.put("peak_speed_m_s", peak);
    row.put("creep_bound_m_s", creep);
    row.put("newtonian_speed_m_s", newtonian);
    row.put("peak_over_creep_bound", peak / creep);
    row.note =
        "below yield (G H = 0.8 tau_y): peak speed of the middle after 0.2 s / Newtonian speed"
            .into();
    Ok(row)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The analytic profile sampled at row centres gives back its plug within
    /// half a spacing; a Newtonian profile has none; a flat one is all plug.
    #[test]
    fn plug_from_profile_recovers_the_analytic_plug() {
        let g = body_force();
        let l0 = 0.0025;
        let bins = (HALF_WIDTH / l0).round() as usize;
        let sample = |tau: f64| -> Vec<f64> {
            (0..bins)
                .map(|k| {
                    let s = HALF_WIDTH - (k as f64 + 0.5) * l0;
                    bingham_speed(s, HALF_WIDTH, g, VISCOSITY, tau)
                })
                .collect()
        };
        let tau = PLUG_FRACTION * g * HALF_WIDTH;
        let pi_c = 0.02 * tau / VISCOSITY;
        let plug = plug_from_profile(&sample(tau), l0, pi_c);
        assert!(
            (plug - tau / g).abs() < 0.5 * l0,
            "plug {plug} m against {} m",
            tau / g
        );
        let newtonian = plug_from_profile(&sample(0.0), l0, pi_c);
        assert!(newtonian < l0, "Newtonian profile: plug {newtonian} m");
        let flat = plug_from_profile(&vec![0.1; bins], l0, pi_c);
        assert_eq!(flat, bins as f64 * l0);
    }

    #[test]
    fn analytic_profile_is_continuous_and_flat_in_the_plug() {
        let (h, g, eta, tau) = (0.05, 22563.0, 50.0, 300.0);
        let y0 = tau / g;
        assert_eq!(
            bingham_speed(0.0, h, g, eta, tau),
            bingham_speed(0.9 * y0, h, g, eta, tau)
        );
        let a = bingham_speed(y0 - 1e-9, h, g, eta, tau);
        let b = bingham_speed(y0 + 1e-9, h, g, eta, tau);
        assert!((a - b).abs() < 1e-6);
        assert_eq!(bingham_speed(h, h, g, eta, tau), 0.0);
        // Newtonian limit: G H^2 / (2 eta) on the centre line
        assert!((bingham_speed(0.0, h, g, eta, 0.0) - g * h * h / (2.0 * eta)).abs() < 1e-12);
        // above the threshold nothing flows
        assert_eq!(bingham_speed(0.0, h, g, eta, 2.0 * g * h), 0.0);
    }

    /// The profile error measures against the layer's own thickness: rows of a
    /// layer 1 % thinner than H, sampled from its analytic profile, compare
    /// exactly with that thickness and not with H (which reads a few percent
    /// off, the size of the effect the measure removes).
    #[test]
    fn profile_error_compares_with_the_given_thickness() {
        let g = body_force();
        let l0 = 0.0025;
        let tau = PLUG_FRACTION * g * HALF_WIDTH;
        let h = 0.99 * HALF_WIDTH;
        let rows = (HALF_WIDTH / l0).round() as usize;
        let speed: Vec<f64> = (0..rows)
            .map(|k| {
                let s = h - (k as f64 + 0.5) * l0;
                if s < 0.0 {
                    f64::NAN
                } else {
                    bingham_speed(s, h, g, VISCOSITY, tau)
                }
            })
            .collect();
        assert!(profile_error(&speed, h, l0, tau) < 1e-12);
        let off = profile_error(&speed, HALF_WIDTH, l0, tau);
        assert!(off > 0.01 && off < 0.1, "error against H: {off}");
    }

    /// Before the film moves, its thickness from the middle third's particle
    /// count is the initial H at every validation spacing: one lattice column
    /// per bin, so a change later is the layer's, not the binning's.
    #[test]
    fn middle_thickness_reads_the_initial_layer() {
        for l0 in [0.01, 0.005, 0.0025] {
            let tau = PLUG_FRACTION * body_force() * HALF_WIDTH;
            let sim = Simulation::from_scene(&scene(l0, tau, 0.02).unwrap()).unwrap();
            let h = middle_thickness(&sim, l0);
            assert!((h - HALF_WIDTH).abs() < 1e-12, "l0 {l0}: {h} m");
        }
    }
}
