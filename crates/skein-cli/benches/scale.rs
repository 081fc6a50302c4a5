//! The scale table of `skein bench` (docs/performance.md), as a cargo bench:
//! `cargo bench -p skein-cli --bench scale`.

fn main() {
    // `cargo test --benches` runs this with `--test`: a tiny table then.
    let quick = std::env::args().any(|a| a == "--test");
    let (sizes, steps): (&[usize], u64) =
        if quick { (&[100, 1000], 20_000) } else { (&[100, 1_000, 10_000, 100_000], 20_000_000) };
    let rows = skein_cli::bench::table(sizes, steps, 20_000).expect("benchmark runs");
    print!("{}", skein_cli::bench::format_table(&rows));
}
