#!/usr/bin/env bash
# Run one device script with its files packed into $OUT/<name>.tgz, since the
# device hands back at most a few files per call; the script's last 40 lines
# of output print again at the end as its summary.
#   run(command="bash scripts/packed.sh scripts/sph_dambreak_gpu.sh")
set -uo pipefail
[ $# -ge 1 ] || { echo "usage: packed.sh SCRIPT [ARGS...]" >&2; exit 2; }
FINAL=${OUT:-out}
name=$(basename "$1" .sh)
W=$FINAL/$name.work
mkdir -p "$W"
OUT=$W bash "$@" > "$W/$name.log" 2>&1
status=$?
tar czf "$FINAL/$name.tgz" -C "$W" . 2>/dev/null
rm -rf "$W"
tar xzf "$FINAL/$name.tgz" -O "./$name.log" 2>/dev/null | tail -n 40
echo "== $name exit $status, files in $name.tgz"
exit $status
