//! One row of `validate dam-break` at any spacing (the Martin & Moyce front
//! error of `validate/dam_break.rs`), printed as the validation row's JSON.
//! With the spacing moved in its last place it measures how far the row moves
//! under rounding alone (docs/BENCH.md, eighteenth session), the yardstick
//! for a change that moves every bit of a water run.
//!
//! `dam_at L0 [THREADS]`, e.g. `dam_at 0.0036499999999999996 1`: the finest
//! validation row, a / 40 in f64. `0.00365` is its neighbour one unit in the
//! last place up, another draw (14.30 % against 14.53 % in the eighteenth
//! session; 14.75 % against 14.57 % with the nineteenth session's
//! Gauss-Seidel smoother).
#[path = "common/one_row.rs"]
mod one_row;
use concrete_mps::validate::dam_break;

const USAGE: &str = "dam_at L0 [THREADS]";

fn main() {
    let l0 = one_row::required(1, USAGE);
    let threads = one_row::threads(2, USAGE);
    one_row::run(threads, &format!("dam break at {l0} m"), || {
        dam_break::one(l0)
    });
}
