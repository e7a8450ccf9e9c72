//! One row of `validate dam-break` at any spacing (the Martin & Moyce front
//! error of `validate/dam_break.rs`), printed as the validation row's JSON.
//! With the spacing moved in its last place it measures how far the row moves
//! under rounding alone (docs/BENCH.md, eighteenth session), the yardstick
//! for a change that moves every bit of a water run.
//!
//! `dam_at L0 [THREADS]`, e.g. `dam_at 0.00365 1` (the finest validation row is
//! a / 40 = 0.00365 m).
#[path = "common/one_row.rs"]
mod one_row;
use concrete_mps::validate::dam_break;
use one_row::arg;

fn main() {
    let Some(l0) = arg(1) else {
        eprintln!("usage: dam_at L0 [THREADS]");
        std::process::exit(2);
    };
    let threads = arg(2).unwrap_or(1.0) as usize;
    one_row::run(threads, &format!("dam break at {l0} m"), || {
        dam_break::one(l0)
    });
}
