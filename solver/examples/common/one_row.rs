//! Shared by the examples that run one validation row (`film_at`,
//! `slump_at`, `dam_at`): the numeric arguments (required ones and the
//! thread count checked), the thread pool, and the row printed as
//! pretty JSON (or the error, exit 1).
use concrete_mps::validate::Row;

/// Numeric argument `k` of the command line (1-based), if given and a number.
pub fn arg(k: usize) -> Option<f64> {
    std::env::args().nth(k).and_then(|s| s.parse::<f64>().ok())
}

/// Numeric argument `k`, or the usage line on stderr and exit 2.
pub fn required(k: usize, usage: &str) -> f64 {
    arg(k).unwrap_or_else(|| {
        eprintln!("usage: {usage}");
        std::process::exit(2);
    })
}

/// Thread count from argument `k` (default 1): a whole number of at least 1,
/// or the usage line and exit 2 (a cast would turn -1 or 0.5 into 0, which
/// rayon reads as "every core").
pub fn threads(k: usize, usage: &str) -> usize {
    match arg(k) {
        None => 1,
        Some(t) if t >= 1.0 && t.fract() == 0.0 && t <= 1024.0 => t as usize,
        Some(t) => {
            eprintln!("threads must be a whole number from 1 to 1024, not {t}; usage: {usage}");
            std::process::exit(2);
        }
    }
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
