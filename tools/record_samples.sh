#!/usr/bin/env bash
# Re-records the sample sessions in recordings/ (see recordings/README.md) with the current
# build. Needed whenever the perception pipeline or the decision changes: a recording holds the
# decisions of the code that made it, and `record_replay` / `gui_playback` check that replay
# reproduces them exactly. Usage: tools/record_samples.sh [path/to/dorsal]
set -euo pipefail
cd "$(dirname "$0")/.."
DORSAL="${1:-}"
if [[ -z "$DORSAL" ]]; then
  cargo build -p dorsal --locked
  DORSAL="${CARGO_TARGET_DIR:-target}/debug/dorsal"
fi
common=(--source sim --foxglove-image-hz 2 --no-clouds --params recordings/sample_params.json)
"$DORSAL" record "${common[@]}" --scene phase1/03 --seconds 6 --seed 1 --out recordings/phase1_03.mcap
"$DORSAL" record "${common[@]}" --scene phase2/A --place 2 --seconds 2 --seed 2 --out recordings/phase2_A.mcap
for f in recordings/phase1_03.mcap recordings/phase2_A.mcap; do
  size=$(stat -c %s "$f")
  if (( size >= 5000000 )); then
    echo "record_samples: $f is $size bytes, over the 5 MB limit: record fewer seconds" >&2
    exit 1
  fi
  "$DORSAL" replay "$f" --json | python3 -c 'import json,sys; d=json.load(sys.stdin); print(sys.argv[1], d["frames"], "frames,", d["differences"], "differences"); sys.exit(d["differences"] != 0)' "$f"
done
