//! Shared by the examples that run one validation row (`film_at`,
//! `slump_at`): print the row as pretty JSON, or the error, and exit 1 on
//! failure.
use concrete_mps::validate::Row;

pub fn print_or_exit(result: Result<Row, String>, what: &str) {
    match result {
        Ok(row) => match serde_json::to_string_pretty(&row) {
            Ok(s) => println!("{s}"),
            Err(e) => {
                eprintln!("json: {e}");
                std::process::exit(1);
            }
        },
        Err(e) => {
            eprintln!("{what}: {e}");
            std::process::exit(1);
        }
    }
}
