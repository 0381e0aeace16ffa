#!/bin/bash
# usage: scratch/five.sh TAG [--set ...]: the 5 single-domain runs
tag=$1; shift
for i in 0 1 2 3 4; do
  scratch/run.sh ${tag}_$i configs/single.toml --set "train_domains.paths=[\"scratch/maps5/office-s0-0$i.map\"]" "$@" > /dev/null
  echo "== map $i"; grep -A20 "^rc" scratch/${tag}_$i.log | grep -v "live"
done
