#!/usr/bin/env bash
# The memory and place-input ablation of docs/results.md ("Teaching the house"): every run is
# one `feedtta adapt`, its report kept as JSON, then one table of Δ SR (stream / held-out,
# mean of seeds and each seed) per world and policy.
#
#   scripts/memory-ablation.sh WORLD SPLIT POLICY OUT [SEEDS]
#
# WORLD is a world spec (`reverie:../shared/data/reverie`), SPLIT val-seen or val-unseen,
# POLICY a checkpoint or `cached` (the world's cached base policy), OUT a folder for the
# reports; SEEDS defaults to "1 2 3". FEEDTTA (default target/release/feedtta) is the binary.
# Reports already in OUT are kept, so an interrupted run continues where it stopped.
set -euo pipefail
world=$1 split=$2 policy=$3 out=$4 seeds=${5:-1 2 3}
bin=${FEEDTTA:-target/release/feedtta}
mkdir -p "$out"
policy_flag=()
[ "$policy" != cached ] && policy_flag=(--policy "$policy")

variants=(
  "feedtta|"
  "feedtta, places|--places on"
  "feedtta, memory|--memory on"
  "feedtta, places + memory|--places on --memory on"
  "memory, no updates|--method none --memory on"
  "atena|--method atena --lr 0.0001"
  "atena, places|--method atena --lr 0.0001 --places on"
  "atena, memory|--method atena --lr 0.0001 --memory on"
  "atena, places + memory|--method atena --lr 0.0001 --places on --memory on"
  "feedtta, --budget 200|--budget 200"
  "feedtta, places + memory, --budget 200|--budget 200 --places on --memory on"
  "feedtta, places + memory, inverted|--places on --memory on --oracle inverted"
  "feedtta, places + memory, noisy:0.5|--places on --memory on --oracle noisy:0.5"
)
for v in "${variants[@]}"; do
  name=${v%%|*} flags=${v#*|}
  for s in $seeds; do
    file="$out/$(echo "$name" | tr -c 'a-z0-9\n' '-')-$s.json"
    [ -s "$file" ] && continue
    # shellcheck disable=SC2086
    "$bin" adapt --world "$world" --split "$split" "${policy_flag[@]}" --seed "$s" $flags \
      --json "$file.tmp" >/dev/null
    mv "$file.tmp" "$file"
  done
done

python3 - "$out" "${variants[@]}" <<'EOF'
import glob, json, re, sys
out, variants = sys.argv[1], sys.argv[2:]
print("| variant | stream Δ SR | held-out Δ SR | stream SR | held-out SR |")
print("| --- | --- | --- | --- | --- |")
first = None
for v in variants:
    name = v.split("|")[0]
    key = re.sub(r"[^a-z0-9\n]", "-", name)
    runs = [json.load(open(f)) for f in sorted(glob.glob(f"{out}/{key}-[0-9]*.json"))]
    if not runs:
        continue
    d = lambda a, b: [x[a]["sr"] - x[b]["sr"] for x in runs]
    st, he = d("metrics", "base_metrics"), d("heldout_metrics", "heldout_base_metrics")
    mean = lambda xs: sum(xs) / len(xs)
    each = lambda xs: ", ".join(f"{x:+.1f}" for x in xs)
    if first is None:
        first = runs
        base = mean([x["base_metrics"]["sr"] for x in runs])
        held = mean([x["heldout_base_metrics"]["sr"] for x in runs])
        print(f"| base policy | | | {base:.2f} | {held:.2f} |")
    print(f"| {name} | {mean(st):+.2f} ({each(st)}) | {mean(he):+.2f} ({each(he)}) | "
          f"{mean([x['metrics']['sr'] for x in runs]):.2f} | "
          f"{mean([x['heldout_metrics']['sr'] for x in runs]):.2f} |")
EOF
