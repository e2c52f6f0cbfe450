#!/usr/bin/env bash
# Runs every fuzz target of a build-fuzz folder for FUZZ_SECONDS each (make fuzz), after replaying
# its committed regression inputs (tests/data/fuzz/<target>/): seeds made
# afresh (fuzz_make_seeds) into <build>/corpus/<target>, which keeps what
# earlier runs found; a finding (crash, sanitizer report, timeout, out-of-memory, leak) is saved
# under <build>/findings/. Prints per target the executions, exec/s and the finding, if any, and
# exits 1 when a target found something.
# Usage: fuzz/run.sh <build-fuzz> <seconds> [target...]
set -uo pipefail
build=$(cd "${1:?usage: fuzz/run.sh <build-fuzz> <seconds> [target...]}" && pwd) || exit 1
seconds=${2:-60}
shift 2 || shift $#
here=$(cd "$(dirname "$0")" && pwd)
# Real files for seeds: the data folder of docs/DATA.md, when there is one.
data=${FVL_DATA_DIR:-$here/../../shared/data}
targets=("$@")
[[ ${#targets[@]} -gt 0 ]] || read -r -a targets <<<"$(tr ';' ' ' <"$build/fuzz_targets.txt")"

seeds=$build/seeds
rm -rf "$seeds"
"$build/fuzz/fuzz_make_seeds" "$seeds" "$data" >/dev/null || exit 1
mkdir -p "$build/findings" "$build/logs"

status=0
printf '%-16s %12s %9s %8s  %s\n' target executions exec/s seconds found
for t in "${targets[@]}"; do
  corpus=$build/corpus/$t
  mkdir -p "$corpus"
  cp -n "$seeds/$t"/* "$corpus/" 2>/dev/null
  log=$build/logs/$t.log
  # The committed regression inputs first: each must still run clean.
  regressions=("$here/../tests/data/fuzz/$t"/*)
  if [[ -e ${regressions[0]} ]] && ! ( cd "$build" && "./fuzz/fuzz_$t" "${regressions[@]}" ) >"$log.regressions" 2>&1; then
    status=1
    printf '%-16s %12s %9s %8s  %s\n' "$t" - - - "a regression input of tests/data/fuzz/$t fails again (log $log.regressions)"
    continue
  fi
  dict=()
  [[ -f $here/dict/$t.dict ]] && dict=(-dict="$here/dict/$t.dict")
  # 10 s per input is a hang; 2 GB resident or a single 1 GB allocation is an unbounded allocation.
  ( cd "$build" && "./fuzz/fuzz_$t" "$corpus" "${dict[@]}" -max_total_time="$seconds" -timeout=10 \
      -rss_limit_mb=2048 -malloc_limit_mb=1024 -max_len=65536 -print_final_stats=1 \
      -artifact_prefix="findings/$t-" ) >"$log" 2>&1
  rc=$?
  runs=$(grep -oE 'stat::number_of_executed_units: *[0-9]+' "$log" | grep -oE '[0-9]+$' | tail -1)
  speed=$(grep -oE 'stat::average_exec_per_sec: *[0-9]+' "$log" | grep -oE '[0-9]+$' | tail -1)
  took=$(grep -oE 'Done [0-9]+ runs in [0-9]+ second' "$log" | grep -oE '[0-9]+ second' | grep -oE '[0-9]+')
  found=nothing
  if [[ $rc -ne 0 ]]; then
    status=1
    what=$(grep -m1 -oE 'SUMMARY: [A-Za-z]+Sanitizer: [^ ]+( [^ ]+)?|ERROR: libFuzzer: [a-z-]+|runtime error: .{0,80}|terminate called after throwing an instance of .*' "$log" | head -1)
    input=$(grep -oE "findings/$t-[a-z-]+-[0-9a-f]+" "$log" | tail -1)
    found="${what:-exit status $rc} -> ${input:-no input saved} (log $log)"
  fi
  printf '%-16s %12s %9s %8s  %s\n' "$t" "${runs:-?}" "${speed:-?}" "${took:-?}" "$found"
done
exit $status
