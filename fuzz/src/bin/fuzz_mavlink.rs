//! AFL++ target `mavlink` (`glo_fuzz::mavlink`): `bash scripts/fuzz.sh mavlink`, see fuzz/README.md.

fn main() {
    afl::fuzz!(|data: &[u8]| {
        glo_fuzz::mavlink(data);
    });
}
