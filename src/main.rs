//! The `deskrange` binary: parse the command line and hand off to [`deskrange::cli`].

use clap::Parser as _;

fn main() -> std::process::ExitCode {
    let cli = deskrange::cli::Cli::parse();
    match deskrange::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        // A closed pipe (`deskrange solve … | head`) is the reader's choice, not a failure.
        Err(e)
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) =>
        {
            std::process::ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
