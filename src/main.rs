//! The `eecpp` binary: see `eecpp --help`. The command line (`cli`) lives
//! here, not in the library: nothing else may depend on it.

mod cli;

#[allow(unsafe_code)]
fn main() -> std::process::ExitCode {
    // Like any Unix filter, stop quietly when the reader goes away
    // (`eecpp plan … | head`) instead of panicking on the broken pipe. Not
    // for the daemon: a journald restart must not kill it.
    #[cfg(unix)]
    if std::env::args().nth(1).as_deref() != Some("daemon") {
        // SAFETY: restores the default disposition of SIGPIPE before any
        // thread is started; no handler code runs.
        unsafe {
            libc::signal(libc::SIGPIPE, libc::SIG_DFL);
        }
    }
    cli::run()
}
