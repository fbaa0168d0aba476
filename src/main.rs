//! `comanip`: run, check and benchmark scenes (the command line is `comanip::cli`).

fn main() {
    comanip::cli::main();
}
