#!/bin/bash
# Runs every libFuzzer target (or the ones named) for a bounded time, one after another, and prints
# one summary line per target. See docs/fuzzing.md.
#
#   fuzz/run.sh                        # every target, 600 s each
#   SECS=3600 fuzz/run.sh network      # one target, an hour
#   NOBUILD=1 fuzz/run.sh rule         # reuse the last build
#
# Builds once with `cargo +nightly fuzz build` (so edits made while it runs do not restart it),
# seeds each corpus/<target>/ from the repository's own files if it is empty, then runs the built
# binaries. Crashes, timeouts and OOMs land in artifacts/<target>/; network and snapshot run in
# fork mode so that a known open finding does not end the run.
set -u
cd "$(dirname "$0")"
ROOT=$(cd .. && pwd)
TARGET_DIR=${CARGO_TARGET_DIR:-$ROOT/target-fuzz}
BIN=$TARGET_DIR/x86_64-unknown-linux-gnu/release
SECS=${SECS:-600}
TARGETS=("$@")
[ ${#TARGETS[@]} -eq 0 ] && TARGETS=(chip_config network rule case_json snapshot)

if [ -z "${NOBUILD:-}" ]; then
  cargo +nightly fuzz build --target-dir "$TARGET_DIR" || exit 1
fi

seed() {
  local t=$1 dir=corpus/$1
  mkdir -p "$dir" "artifacts/$t"
  [ -n "$(ls -A "$dir")" ] && return
  case $t in
    chip_config) cp "$ROOT"/chip-configs/*.ron "$dir"/ ;;
    network) cp "$ROOT"/examples/networks/*.ron "$dir"/ ;;
    rule)
      # The rule strings of the learning oracle cases, one per file, and `dw|dd|dt` profiles.
      python3 - "$ROOT" "$dir" <<'PY'
import glob, json, os, sys
root, out = sys.argv[1], sys.argv[2]
for f in sorted(glob.glob(f"{root}/tests/data/oracle/learning/*.json")):
    rule = json.load(open(f)).get("rule", {})
    parts = [rule[k] for k in ("dw", "dd", "dt") if isinstance(rule.get(k), str)]
    name = os.path.basename(f)
    for i, p in enumerate(parts):
        open(f"{out}/{name}-{i}", "w").write(p)
    open(f"{out}/{name}-profile", "w").write("|".join(parts))
PY
      ;;
    case_json)
      # The small oracle cases (the training ones train for minutes, the large one is slow).
      find "$ROOT"/tests/data/oracle -name '*.json' -size -80k ! -name 'train_*' ! -name 'reset_*' \
        -exec cp {} "$dir"/ \; ;;
    snapshot)
      # Real board snapshots in the target's input shape, written by the proptest tier.
      (cd "$ROOT" && BMU_WRITE_SNAPSHOT_CORPUS="$PWD/fuzz/$dir" \
        cargo test --release --test prop_snapshot the_seed_snapshots_restore -q) ;;
  esac
}

for t in "${TARGETS[@]}"; do
  seed "$t"
  extra=(-timeout=10)
  case $t in
    network|snapshot) extra+=(-fork=1 -ignore_crashes=1 -ignore_timeouts=1 -ignore_ooms=1) ;;
  esac
  before=$(ls "corpus/$t" | wc -l)
  start=$(date +%s)
  "$BIN/$t" "corpus/$t" -artifact_prefix="artifacts/$t/" -max_total_time="$SECS" -rss_limit_mb=4096 \
    -print_final_stats=1 "${extra[@]}" > "artifacts/$t.log" 2>&1
  rc=$?
  execs=$(grep -Eo '^#[0-9]+' "artifacts/$t.log" | tail -1 | tr -d '#')
  echo "FUZZ target=$t rc=$rc seconds=$(( $(date +%s) - start )) executions=${execs:-?} corpus=$before->$(ls "corpus/$t" | wc -l) artifacts=$(ls "artifacts/$t" | wc -l) load=\"$(cut -d' ' -f1-3 /proc/loadavg)\""
done
