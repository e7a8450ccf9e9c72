//! The `concrete-mps` command line.

use clap::Parser;
use concrete_mps::cli::{bench, run, sweep, validate, Cli, Command};
use concrete_mps::scene::{builtin_text, BUILTINS};
use concrete_mps::Scene;

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => run::run(&args).map(|o| {
            if !args.quiet {
                run::report(&o);
            }
        }),
        Command::Sweep(args) => sweep::sweep(&args),
        Command::Validate(args) => validate::validate(&args).map(|_| ()),
        Command::Bench(args) => bench::bench(&args),
        Command::Scenes { name } => match name {
            Some(n) => match builtin_text(&n) {
                Some(t) => {
                    print!("{t}");
                    Ok(())
                }
                None => Err(format!("no built-in scene `{n}`")),
            },
            None => {
                for (n, _) in BUILTINS {
                    let d = Scene::builtin(n).map(|s| s.description).unwrap_or_default();
                    println!("{n:<14} {d}");
                }
                Ok(())
            }
        },
    };
    if let Err(e) = result {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}
