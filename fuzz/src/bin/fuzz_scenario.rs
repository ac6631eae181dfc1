//! AFL++ target `scenario` (`glo_fuzz::scenario`): `bash scripts/fuzz.sh scenario`, see fuzz/README.md.

fn main() {
    afl::fuzz!(|data: &[u8]| {
        glo_fuzz::scenario(data);
    });
}
