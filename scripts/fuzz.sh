#!/usr/bin/env bash
# Builds the cargo-fuzz targets (fuzz/, docs/FUZZING.md) and runs each for a fixed time from the
# seed corpus that scripts/fuzz_corpus.py generates from protocol/examples/. Fails on any crash,
# panic, failed check or input slower than --timeout; the input is kept in fuzz/artifacts/.
#
#   scripts/fuzz.sh [--seconds N] [--timeout S] [TARGET...]     (default: 20 s each, all targets)
#
# Installs cargo-fuzz from crates.io when it is missing. Runs on stable Rust: `-s none` builds with
# libFuzzer's coverage instrumentation but without a sanitizer, whose -Z flag needs nightly.
set -euo pipefail
cd "$(dirname "$0")/.."

seconds=20
timeout=10
targets=()
while [ $# -gt 0 ]; do
  case "$1" in
    --seconds) seconds="$2"; shift 2 ;;
    --timeout) timeout="$2"; shift 2 ;;
    -h|--help) sed -n '2,9p' "$0"; exit 0 ;;
    -*) echo "fuzz.sh: unknown option $1" >&2; exit 2 ;;
    *) targets+=("$1"); shift ;;
  esac
done
if [ ${#targets[@]} -eq 0 ]; then
  targets=(decode frame session)
fi
if ! cargo fuzz --version >/dev/null 2>&1; then
  echo "fuzz.sh: installing cargo-fuzz from crates.io" >&2
  cargo install cargo-fuzz --version 0.13.2 --locked
fi

root="$PWD"
python3 scripts/fuzz_corpus.py --out "$root/fuzz/corpus" >/dev/null
cd fuzz
# fuzz/ is its own workspace, so the workspace-wide `cargo fmt --all` does not see it.
cargo fmt -- --check
cargo fuzz build -s none

for t in "${targets[@]}"; do
  log="$root/fuzz/artifacts/$t.log"
  mkdir -p "$root/fuzz/artifacts/$t"
  echo "fuzz $t for ${seconds}s"
  if ! cargo fuzz run -s none "$t" "$root/fuzz/corpus/$t" -- \
      -dict="$root/fuzz/dict" -max_total_time="$seconds" -timeout="$timeout" \
      -print_final_stats=1 >"$log" 2>&1; then
    tail -n 60 "$log" >&2
    echo "fuzz $t FAILED: full log $log; the input is in fuzz/artifacts/$t/" >&2
    exit 1
  fi
  # The last status line carries libFuzzer's coverage (cov), features (ft) and corpus size.
  final=$(sed -n 's/^#[0-9]*[[:space:]]*DONE[[:space:]]*//p' "$log" | tail -n 1)
  execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$log")
  rate=$(sed -n 's/^stat::average_exec_per_sec: *//p' "$log")
  echo "fuzz $t ok: ${execs} executions (${rate}/s); ${final}"
done
