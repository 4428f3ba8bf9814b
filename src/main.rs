//! `knockopt` command line: a thin layer over the library.

mod cli;

fn main() {
    // Behave like other command-line tools when the output pipe closes (`| head`): exit
    // quietly instead of panicking on a failed print.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread is started.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    std::process::exit(cli::run());
}
