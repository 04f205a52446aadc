#!/bin/bash
# Person-independent cross-validation on the IMM training persons 01-24 only
# (4 folds of 6 persons), so settings can be chosen without the test persons
# 25-30. Usage: tools/imm-cv.sh BUILD DATA [aam-eval imm options...]
# Prints each fold's fit-from-box row and the pooled statistics (with --auto,
# also the automatic search's).
set -euo pipefail
build=$1; data=$2; shift 2
folds=("1-6:7-24" "7-12:1-6,13-24" "13-18:1-12,19-24" "19-24:1-18")
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
for f in "${folds[@]}"; do
  val=${f%%:*}; train=${f##*:}
  "$build/tools/aam-eval" imm --data "$data" --train "$train" --test "$val" --csv "$tmp/$val.csv" "$@" \
    | grep -E "fit from box|auto \(" | sed "s/^/  val $val: /"
done
python3 - "$tmp"/*.csv <<'PY'
import csv, sys, statistics as st
e, ms = [], []
for p in sys.argv[1:]:
    for r in csv.DictReader(open(p)):
        e.append(float(r['fit_error'])); ms.append(float(r['fit_ms']))
n = len(e)
print(f"pooled n={n}: mean {st.mean(e):.4f} median {st.median(e):.4f} "
      f"<0.06 {100*sum(x<0.06 for x in e)/n:.1f} % <0.10 {100*sum(x<0.10 for x in e)/n:.1f} % "
      f"median {st.median(ms):.1f} ms/fit")
# With --auto: Algorithm 1 over the whole image, found within 0.10.
rows = [r for p in sys.argv[1:] for r in csv.DictReader(open(p)) if r.get('auto_found', '') != '']
if rows:
    a = [float(r['auto_error']) for r in rows if int(r['auto_found'])]
    ok = sum(int(r['auto_found']) and float(r['auto_error']) < 0.10 for r in rows)
    print(f"auto pooled n={len(rows)}: found within 0.10 {100*ok/len(rows):.1f} %, "
          f"mean {st.mean(a) if a else float('nan'):.4f} over the found, "
          f"median {st.median(float(r['auto_ms']) for r in rows):.0f} ms/search")
PY
