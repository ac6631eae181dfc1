//! AFL++ target `cdr` (`glo_fuzz::cdr`): `bash scripts/fuzz.sh cdr`, see fuzz/README.md.

fn main() {
    afl::fuzz!(|data: &[u8]| {
        glo_fuzz::cdr(data);
    });
}
