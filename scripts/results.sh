#!/usr/bin/env bash
# The evidence (`make results`): `derl run` of the DERL search
# (examples/<domain>/derl.toml) and the DERL-pop search (derl-pop.toml) for
# outer seeds 0-4, then `derl results` writes the generated section of
# the domain's results page from the runs' results.json.
#
#   scripts/results.sh
#
# Environment (all optional):
#   DOMAIN=household       the example directory, examples/<domain>/ (household, lab, arith)
#   SEEDS="0 1 2 3 4"      outer seeds
#   CONFIGS="derl derl-pop" run configs under examples/<domain>/
#   OUT=runs/results       run directories, OUT/<config>-s<seed>/ (runs/results-<domain>
#                          for a domain other than household)
#   KEEP=docs/evidence/<domain>  where the small files the docs quote are copied
#                          (results.json, results.md, leaderboard.json, race.json)
#   DOC=docs/results.md    the file whose generated section is replaced
#                          (docs/results-<domain>.md for a domain other than household)
#   NICE=10                niceness of the runs (the machine is shared)
#   DERL=target/release/derl
#
# Takes hours on 2 cores (docs/results.md says how long it took). Re-runnable:
# a finished run (results.json present) is kept, an unfinished one is resumed
# from its last checkpoint, so after a kill the script continues where it stopped.
# Each run's wall/CPU time (/usr/bin/time -v) and the load average before and
# after go to OUT/<run>.time and OUT/<run>.load.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
read -r -a SEEDS <<< "${SEEDS:-0 1 2 3 4}"
read -r -a CONFIGS <<< "${CONFIGS:-derl derl-pop}"
DOMAIN="${DOMAIN:-household}"
[ -d "examples/$DOMAIN" ] || { echo "no example directory examples/$DOMAIN (DOMAIN=$DOMAIN)" >&2; exit 1; }
if [ "$DOMAIN" = household ]; then
    OUT="${OUT:-runs/results}"
    DOC="${DOC:-docs/results.md}"
else
    OUT="${OUT:-runs/results-$DOMAIN}"
    DOC="${DOC:-docs/results-$DOMAIN.md}"
fi
KEEP="${KEEP:-docs/evidence/$DOMAIN}"
NICE="${NICE:-10}"
DERL="${DERL:-$ROOT/target/release/derl}"
[ -x "$DERL" ] || { echo "no derl binary at $DERL; run make build (or set DERL=...)" >&2; exit 1; }
TIME=()
[ -x /usr/bin/time ] && TIME=(/usr/bin/time -v)
mkdir -p "$OUT"

start=$(date +%s)
runs=()
for seed in "${SEEDS[@]}"; do
    for c in "${CONFIGS[@]}"; do
        cfg="examples/$DOMAIN/$c.toml"
        [ -f "$cfg" ] || { echo "no run config $cfg" >&2; exit 1; }
        name="$c-s$seed"
        dir="$OUT/$name"
        runs+=("$dir")
        if [ -f "$dir/results.json" ]; then
            echo "$name: finished earlier, kept ($dir)"
            continue
        fi
        if [ -f "$dir/config.toml" ]; then
            echo "$name: resuming $dir"
            args=(run --resume "$dir" --quiet)
        else
            echo "$name: derl run $cfg --seed $seed"
            args=(run "$cfg" --out "$dir" --seed "$seed" --quiet)
        fi
        uptime > "$OUT/$name.load"
        if ! nice -n "$NICE" "${TIME[@]}" "$DERL" "${args[@]}" > "$OUT/$name.log" 2> "$OUT/$name.time"; then
            echo "FAILED: $name (see $OUT/$name.log and $OUT/$name.time)" >&2
            exit 1
        fi
        uptime >> "$OUT/$name.load"
        grep -E "Elapsed|User time|System time" "$OUT/$name.time" | sed "s/^\s*/  $name: /" || true
    done
done

# The table is written from the copies, so the runs the doc names are committed.
kept=()
for dir in "${runs[@]}"; do
    keep="$KEEP/$(basename "$dir")"
    mkdir -p "$keep"
    for f in results.json results.md leaderboard.json race.json; do
        if [ -f "$dir/$f" ]; then cp "$dir/$f" "$keep/$f"; fi
    done
    kept+=("$keep")
done
"$DERL" results "${kept[@]}" --write "$DOC"
echo
echo "wrote the generated section of $DOC from ${#runs[@]} runs in $(( ($(date +%s) - start) / 60 )) min;"
echo "the small files the docs quote are in $KEEP/ (commit them with $DOC)"
