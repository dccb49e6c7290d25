#!/bin/bash
# The frames `chad interpolate --size model` writes, one md5 per configuration (every method ×
# every path kind on the demo, three keys), so that two builds can be compared bit for bit:
#
#     benches/model_size_md5.sh OLD_CHAD /tmp/old && benches/model_size_md5.sh NEW_CHAD /tmp/new
#     diff -r --include='*.md5' /tmp/old /tmp/new    # (or compare the .md5 files)
#
# A configuration that fails writes its error beside its .md5 (`<method>-<path>.err`).
set -u
B=$1
OUT=$2
MODEL=${MODEL:-assets/demo.chad}
KEYS=${KEYS:-100@0,116@8,400@20}
rm -rf "$OUT" && mkdir -p "$OUT"
for m in warp flow crossfade detail gan; do
  for p in linear footage manifold spline auto; do
    d=$OUT/$m-$p
    "$B" interpolate --model "$MODEL" --keys "$KEYS" --method $m --path $p --size model --out "$d" >/dev/null 2>"$d.err" \
      || echo "failed: $m $p: $(tail -1 "$d.err")"
    (cd "$d" 2>/dev/null && md5sum ./*.png | md5sum | cut -c1-32) >"$d.md5"
  done
done
