//! AFL++ target `card` (`glo_fuzz::card`): `bash scripts/fuzz.sh card`, see fuzz/README.md.

fn main() {
    afl::fuzz!(|data: &[u8]| {
        glo_fuzz::card(data);
    });
}
