//! Shared by the examples that run one validation row (`film_at`,
//! `slump_at`, `dam_at`): the numeric arguments, the thread pool, and the row printed as
//! pretty JSON (or the error, exit 1).
use concrete_mps::validate::Row;

/// Numeric argument `k` of the command line (1-based), if given and a number.
pub fn arg(k: usize) -> Option<f64> {
    std::env::args().nth(k).and_then(|s| s.parse::<f64>().ok())
}

/// Runs `row` on a pool of `threads` threads and prints its JSON; on any
/// error prints it after `what` and exits 1.
pub fn run(threads: usize, what: &str, row: impl FnOnce() -> Result<Row, String> + Send) {
    let result = concrete_mps::thread_pool(threads)
        .map_err(|e| format!("thread pool: {e}"))
        .and_then(|pool| pool.install(row))
        .and_then(|row| serde_json::to_string_pretty(&row).map_err(|e| format!("json: {e}")));
    match result {
        Ok(s) => println!("{s}"),
        Err(e) => {
            eprintln!("{what}: {e}");
            std::process::exit(1);
        }
    }
}
