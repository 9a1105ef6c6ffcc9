//! The `eecpp` binary: see `eecpp --help`.

fn main() -> std::process::ExitCode {
    eecpp::cli::run()
}
