fn main() {
    eprintln!("sitl: no subcommands yet");
    std::process::exit(2);
}
