//! One row of `validate bingham-poiseuille` at any spacing: the inclined
//! Bingham film of `validate/poiseuille.rs` (plug 0.3 H), its profile error and
//! plug, printed as the validation row's JSON. For spacings finer than the
//! validation's 2.5 mm, to test how the seed-beta plug converges
//! (`l0 / (beta y0)`, the erosion parameter of that module's doc).
//!
//! `film_at L0 [BETA] [THREADS] [SHIFTING]`, e.g. `film_at 0.00125 0.02 2`;
//! SHIFTING replaces the scene's particle shifting coefficient (0: off).
#[path = "common/one_row.rs"]
mod one_row;
use concrete_mps::validate::poiseuille as pz;
use one_row::arg;

const USAGE: &str = "film_at L0 [BETA] [THREADS] [SHIFTING]";

fn main() {
    let l0 = one_row::required(1, USAGE);
    let beta = arg(2).unwrap_or(0.02);
    let threads = one_row::threads(3, USAGE);
    let shifting = arg(4);
    one_row::run(threads, &format!("film at {l0} m"), || {
        pz::flowing_with(l0, beta, pz::PLUG_FRACTION, shifting)
    });
}
