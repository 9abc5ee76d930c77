#!/usr/bin/env bash
# Runs every cargo-fuzz target for SECONDS each (default 60) and reports
# each one's result; exits 1 if any target found a crash.
# Needs the nightly toolchain and cargo-fuzz (`cargo install cargo-fuzz`).
# Usage: bash scripts/fuzz.sh [SECONDS] [TARGET...]
#   crashes are kept in fuzz/artifacts/<target>/, corpora in fuzz/corpus/<target>/
set -uo pipefail
cd "$(dirname "$0")/.."
seconds="${1:-60}"
shift || true
if ! [[ "$seconds" =~ ^[0-9]+$ ]] || (( seconds < 1 )); then
    echo "usage: bash scripts/fuzz.sh [SECONDS] [TARGET...] (SECONDS a positive integer)" >&2
    exit 2
fi
if ! cargo +nightly fuzz --version >/dev/null 2>&1; then
    echo "scripts/fuzz.sh: needs the nightly toolchain and cargo-fuzz: rustup toolchain install nightly && cargo install cargo-fuzz" >&2
    exit 2
fi
targets=("$@")
if (( ${#targets[@]} == 0 )); then
    mapfile -t targets < <(cargo +nightly fuzz list)
fi
echo "building ${#targets[@]} targets (release, with sanitizers; the first build compiles HDF5)..." >&2
if ! cargo +nightly fuzz build -O >fuzz/build.log 2>&1; then
    echo "scripts/fuzz.sh: build failed, see fuzz/build.log" >&2
    exit 1
fi
failed=0
printf '%-16s %-8s %s\n' target result detail
for t in "${targets[@]}"; do
    log="fuzz/artifacts/$t.log"
    mkdir -p "fuzz/artifacts/$t" "fuzz/corpus/$t"
    # 2 GiB: an unbounded allocation on crafted input is a finding too.
    cargo +nightly fuzz run -O "$t" -- -max_total_time="$seconds" -rss_limit_mb=2048 -timeout=10 >"$log" 2>&1
    rc=$?
    runs=$(grep -oE '#[0-9]+' "$log" | tail -1)
    cov=$(grep -oE 'cov: [0-9]+' "$log" | tail -1)
    if (( rc == 0 )); then
        printf '%-16s %-8s %s\n' "$t" ok "${runs#\#} runs, $cov"
    else
        failed=1
        printf '%-16s %-8s %s\n' "$t" FAILED "rc=$rc, see $log and fuzz/artifacts/$t/"
    fi
done
exit "$failed"
