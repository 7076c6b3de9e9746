fn main() {
    eprintln!("vesselnav: no command yet");
    std::process::exit(2);
}
