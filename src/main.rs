use clap::Parser;

fn main() {
    let cli = voxflow::cli::Cli::parse();
    std::process::exit(voxflow::cli::main_with(cli));
}
