//! Writes the seeds of every target (`glo_fuzz::seeds::all`) to `corpus/<target>/seed-*`
//! (replacing the seed files, keeping every other corpus file):
//! `cargo run --release --example make_seeds [-- DIR]`.

use std::path::PathBuf;

fn main() {
    let root = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("corpus"));
    for s in glo_fuzz::seeds::all() {
        let dir = root.join(s.target);
        std::fs::create_dir_all(&dir).expect("the corpus directory");
        let path = dir.join(&s.name);
        std::fs::write(&path, &s.bytes).expect("a seed file");
        println!("{} ({} bytes)", path.display(), s.bytes.len());
    }
}
