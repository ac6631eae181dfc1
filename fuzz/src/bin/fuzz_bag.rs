//! AFL++ target `bag` (`glo_fuzz::bag`): `bash scripts/fuzz.sh bag`, see fuzz/README.md.

fn main() {
    afl::fuzz!(|data: &[u8]| {
        glo_fuzz::bag(data);
    });
}
