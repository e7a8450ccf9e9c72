//! One row of `validate slump-arrest` at any spacing and beta: the mirrored
//! Bingham column of `validate/slump.rs` run to its full end time (60 s),
//! printed as the validation row's JSON. To run an ensemble of one row with
//! its spacing moved in the last place (how much a row moves under rounding
//! alone: docs/BENCH.md, seventeenth session).
//!
//! `slump_at L0 [BETA] [THREADS]`, e.g. `slump_at 0.010000000000000002 0.001`.
#[path = "common/one_row.rs"]
mod one_row;
use concrete_mps::validate::slump;
use one_row::arg;

const USAGE: &str = "slump_at L0 [BETA] [THREADS]";

fn main() {
    let l0 = one_row::required(1, USAGE);
    let beta = arg(2).unwrap_or(0.001);
    let threads = one_row::threads(3, USAGE);
    let v = slump::Variant {
        spacing: l0,
        beta,
        model: concrete_mps::RheologyModel::Bingham,
    };
    one_row::run(threads, &format!("slump at {l0} m"), || {
        slump::one(v, slump::END_TIME)
    });
}
