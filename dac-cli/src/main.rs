//! `dac`: train, evaluate, resume, sweep, aggregate and plot Decoupled
//! Actor-Critic experiments from the shell, over the built-in algorithms and
//! tasks. The command line itself is the runner library's
//! ([`dac_run::cli`]); see `docs/cli.md`.

fn main() -> std::process::ExitCode {
    dac_run::Registry::builtin().main()
}
