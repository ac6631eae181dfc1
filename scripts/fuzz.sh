#!/usr/bin/env bash
# Coverage-guided fuzzing of GLo's parsers with AFL++ (cargo-afl, stable toolchain): builds the
# targets of fuzz/ (fuzz/README.md) and runs each under afl-fuzz, one at a time, from its corpus
# (fuzz/corpus/<target>/); prints execs_done per target and exits non-zero if any target crashed
# (or hung: a timed-out input that runs to its end when run again alone is only reported), naming
# the inputs under fuzz/out/<target>/default/{crashes,hangs}/.
#
# Usage: bash scripts/fuzz.sh [--short | --execs N | --seconds S] [--cmin] [target...]
#   (default)     1,000,000 executions per target (afl-fuzz -E 1000000)
#   --short       about 25 s per target (afl-fuzz -V 25), for CI
#   --execs N     N executions per target (-E N)
#   --seconds S   S seconds per target (-V S)
#   --cmin        afterwards, minimise each target's queue (afl-cmin) into fuzz/corpus/<target>/
#                 (besides the seeds: smallest first, none over 48 KiB, at most
#                 GLO_FUZZ_CORPUS_KB, default 350, KiB per target)
#   target        cdr mavlink bag card scenario (default: all)
# Environment: CARGO_TARGET_DIR (the AFL build goes to $CARGO_TARGET_DIR/afl, default
# fuzz/target/afl), GLO_FUZZ_OUT (default fuzz/out), GLO_FUZZ_MEM_MB (afl-fuzz -m, default 1024:
# an allocation beyond it is a crash), GLO_FUZZ_TIMEOUT_MS (-t, default 2000).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

all_targets=(cdr mavlink bag card scenario)
limit=(-E 1000000)
cmin=0
targets=()
while [ $# -gt 0 ]; do
    case "$1" in
        --short) limit=(-V 25) ;;
        --execs) limit=(-E "${2:?--execs needs a count}"); shift ;;
        --seconds) limit=(-V "${2:?--seconds needs a count}"); shift ;;
        --cmin) cmin=1 ;;
        -h|--help) sed -n '2,19p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
        -*) echo "fuzz.sh: unknown option $1 (see --help)" >&2; exit 2 ;;
        *)
            if [[ " ${all_targets[*]} " != *" $1 "* ]]; then
                echo "fuzz.sh: unknown target $1 (${all_targets[*]})" >&2
                exit 2
            fi
            targets+=("$1")
            ;;
    esac
    shift
done
[ ${#targets[@]} -gt 0 ] || targets=("${all_targets[@]}")

# cargo-afl (crates.io) builds its own AFL++ (the sources it ships) and the runtime the targets
# link when it is installed; the afl crate of fuzz/Cargo.toml must be of the same version.
afl_version=0.18.2
if ! cargo afl --version >/dev/null 2>&1; then
    echo "== installing cargo-afl $afl_version (builds AFL++)"
    nice cargo install cargo-afl --version "$afl_version" --locked
fi
# (afl-fuzz -h exits non-zero; its usage line says that it is there.)
afl_help=$(cargo afl fuzz -h 2>&1 || true)
if ! grep -q 'afl-fuzz \[ options \]' <<<"$afl_help"; then
    echo "== building AFL++ for this toolchain"
    nice cargo afl config --build --force
fi

build_dir="${CARGO_TARGET_DIR:-$root/fuzz/target}/afl"
echo "== build: the AFL targets (instrumented, release) into $build_dir"
(cd fuzz && CARGO_TARGET_DIR="$build_dir" nice cargo afl build --release --locked --features afl --bins)

out="${GLO_FUZZ_OUT:-$root/fuzz/out}"
mem="${GLO_FUZZ_MEM_MB:-1024}"
timeout_ms="${GLO_FUZZ_TIMEOUT_MS:-2000}"
budget=$(( ${GLO_FUZZ_CORPUS_KB:-350} * 1024 ))
mkdir -p "$out"

stat() { # stat FILE KEY: a value of fuzzer_stats
    sed -n "s/^$2 *: *//p" "$1" 2>/dev/null | head -1
}
count() { # count DIR: the inputs AFL saved there (not its README)
    find "$1" -maxdepth 1 -type f ! -name README.txt 2>/dev/null | wc -l
}

failed=0
summary=()
for t in "${targets[@]}"; do
    bin="$build_dir/release/fuzz_$t"
    dir="$out/$t"
    rm -rf "$dir"
    echo "== fuzz $t: afl-fuzz ${limit[*]} -m $mem -t $timeout_ms -i fuzz/corpus/$t -o $dir"
    # Two cores shared: one fuzzer at a time, niced, bound to no core; no UI.
    AFL_SKIP_CPUFREQ=1 AFL_I_DONT_CARE_ABOUT_MISSING_CRASHES=1 AFL_NO_AFFINITY=1 \
        AFL_NO_UI=1 AFL_FAST_CAL=1 AFL_SKIP_CRASHES=0 \
        nice cargo afl fuzz "${limit[@]}" -m "$mem" -t "$timeout_ms" \
        -i "$root/fuzz/corpus/$t" -o "$dir" -- "$bin" >"$out/$t.log" 2>&1 || {
        echo "afl-fuzz exited non-zero for $t; the end of $out/$t.log:" >&2
        tail -30 "$out/$t.log" >&2
        failed=1
    }
    stats="$dir/default/fuzzer_stats"
    execs=$(stat "$stats" execs_done)
    secs=$(stat "$stats" run_time)
    crashes=$(count "$dir/default/crashes")
    hangs=$(count "$dir/default/hangs")
    summary+=("$(printf '%-9s execs_done %-10s run_time %-6s s  corpus %-5s crashes %s  hangs %s' \
        "$t" "${execs:-?}" "${secs:-?}" "$(stat "$stats" corpus_count)" "$crashes" "$hangs")")
    # A hang is an input that ran past the timeout; on a loaded machine that can be the load.
    # Each is run again alone (twice the timeout): one that then finishes is reported, not failed.
    real_hangs=0
    for f in "$dir"/default/hangs/id*; do
        [ -f "$f" ] || continue
        if ! timeout "$((2 * timeout_ms / 1000 + 1))" "$bin" <"$f" >/dev/null 2>&1; then
            real_hangs=$((real_hangs + 1))
        else
            echo "fuzz $t: $f timed out under afl-fuzz but finishes when run again alone" >&2
        fi
    done
    if [ "$crashes" -gt 0 ] || [ "$real_hangs" -gt 0 ]; then
        echo "fuzz $t: $crashes crashing and $real_hangs hanging inputs in $dir/default/{crashes,hangs}" >&2
        failed=1
    fi
    if [ "$cmin" = 1 ] && [ "$crashes" -eq 0 ]; then
        tmp="$out/$t.cmin"
        rm -rf "$tmp"
        AFL_SKIP_CPUFREQ=1 AFL_NO_AFFINITY=1 nice cargo afl cmin -m "$mem" -t "$timeout_ms" \
            -i "$dir/default/queue" -o "$tmp" -- "$bin" >"$out/$t.cmin.log" 2>&1
        # The seeds stay as they are; the rest of the corpus is replaced by the minimised queue,
        # less the seeds, smallest first up to the budget, named by content (AFL's names carry
        # ':' and ',').
        i=0
        used=0
        find "$root/fuzz/corpus/$t" -type f ! -name 'seed-*' -delete
        seeds=$(sha1sum "$root/fuzz/corpus/$t"/seed-* 2>/dev/null | cut -c1-40 || true)
        while read -r size f; do
            [ "$size" -le $((48 * 1024)) ] || continue
            [ $((used + size)) -le "$budget" ] || break
            h=$(sha1sum "$f" | cut -c1-40)
            grep -q "$h" <<<"$seeds" && continue
            cp "$f" "$root/fuzz/corpus/$t/afl-${h:0:16}"
            used=$((used + size))
            i=$((i + 1))
        done < <(find "$tmp" -type f -printf '%s %p\n' | sort -n)
        echo "fuzz $t: corpus minimised, $i inputs ($used bytes) kept besides the seeds"
    fi
done

echo "== fuzz summary (afl-fuzz ${limit[*]})"
printf '%s\n' "${summary[@]}"
exit "$failed"
