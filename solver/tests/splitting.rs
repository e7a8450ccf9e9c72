//! The viscous step's split from the projection (`solver.viscous_splitting`,
//! `viscosity` module doc), on a case where the two splits must differ: a
//! stiff Newtonian film (eta = 2550 Pa s, the seed's plug viscosity eta_0 =
//! 51 x 50 Pa s) on the inclined no-slip floor of `validate bingham-poiseuille`
//! at l0 = 10 mm and dt = 2e-3 s, where the viscous diffusion number
//! `eta dt / (rho l0^2)` is 22. The film reaches its steady state within a few
//! milliseconds (h^2 rho / eta = 2.3 ms), so after 0.3 s each split shows its
//! own steady state: the incremental split's is exact, the gravity-after
//! split's carries an error of the order of that diffusion number at the wall.

use concrete_mps::scene::ViscousSplitting;
use concrete_mps::validate::poiseuille::{self, bingham_speed, middle_rows, row_speeds};
use concrete_mps::Simulation;

const L0: f64 = 0.01;
const ETA: f64 = 2550.0;

/// Mean relative error of the row speeds of the film's middle third against
/// the Newtonian parabola, after 0.3 s.
fn film_error(split: ViscousSplitting, max_dt: f64) -> f64 {
    let mut s = poiseuille::scene(L0, 0.0, 0.02).unwrap();
    s.material.plastic_viscosity = ETA;
    s.time.end_time = 0.3;
    s.time.max_dt = max_dt;
    s.time.dt = None;
    s.solver.viscous_splitting = split;
    s.validate().unwrap();
    let mut sim = Simulation::from_scene(&s).unwrap();
    sim.advance_to(0.3).unwrap();
    let speeds = row_speeds(&middle_rows(&sim, L0));
    let g = poiseuille::body_force();
    let h = poiseuille::HALF_WIDTH;
    let (mut num, mut den) = (0.0, 0.0);
    for (k, u) in speeds.iter().enumerate() {
        let y = (k as f64 + 0.5) * L0; // above the floor
        let exact = bingham_speed(h - y, h, g, ETA, 0.0);
        num += (u - exact).powi(2);
        den += exact.powi(2);
    }
    let e = (num / den).sqrt();
    eprintln!("{split:?}, max_dt {max_dt:e}: rows {speeds:?}, L2 error {e:.4}");
    e
}

/// Measured 2026-12-15 (L2 error of the rows against the parabola):
///
/// | max_dt | incremental | gravity-after |
/// |---|---|---|
/// | 2e-3 s | 7.0 % | 140 % (the floor row slips at 6.8 mm/s; parabola 1.05) |
/// | 5e-4 s | 7.0 % | 68 % |
/// | 1e-4 s | 7.0 % | 19 % |
///
/// The incremental split's 7 % (rows about 6 % fast) is spatial and does not
/// move with dt; gravity-after's error is O(dt) and falls towards it.
#[test]
fn the_incremental_split_has_the_exact_steady_film_and_gravity_after_does_not() {
    let inc = film_error(ViscousSplitting::Incremental, 2e-3);
    let inc_fine = film_error(ViscousSplitting::Incremental, 5e-4);
    let after = film_error(ViscousSplitting::GravityAfter, 2e-3);
    let after_fine = film_error(ViscousSplitting::GravityAfter, 5e-4);
    assert!(inc < 0.10, "incremental split: film error {inc}");
    assert!(
        (inc - inc_fine).abs() < 0.005,
        "incremental split depends on dt: {inc} at 2e-3 s, {inc_fine} at 5e-4 s"
    );
    assert!(
        after > 0.5 && after > 5.0 * inc,
        "gravity-after: film error {after} (incremental {inc})"
    );
    assert!(
        after_fine < 0.7 * after && after_fine > inc,
        "gravity-after's error should fall with dt towards the incremental one: \
         {after} at 2e-3 s, {after_fine} at 5e-4 s"
    );
}
