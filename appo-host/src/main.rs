//! The `appo` command line: `appo train`, `eval`, `export`, `compare`, `tasks`, `algos`, `bench`.
#![forbid(unsafe_code)]

fn main() -> std::process::ExitCode {
    appo_host::trainer::cli::main()
}
