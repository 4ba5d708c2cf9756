//! The `riskcone` command-line tool.

use clap::Parser;

fn main() {
    let cli = riskcone::cli::Cli::parse();
    if let Err(e) = riskcone::cli::run(cli) {
        eprintln!("error: {e}");
        std::process::exit(2);
    }
}
