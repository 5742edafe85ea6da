//! The `cgps` command line (filled by the service issue).

fn main() {
    eprintln!("cgps: the command line arrives with the service; see the README");
    std::process::exit(2);
}
