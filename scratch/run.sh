#!/bin/bash
# usage: scratch/run.sh NAME CONFIG [--set ...]
name=$1; cfg=$2; shift 2
. /work/exp11/.venv/bin/activate
export OMP_WAIT_POLICY=PASSIVE
cd /work/exp11
start=$(date +%s.%N)
torchnav train --config $cfg --name $name --overwrite --set paths_every=0 "$@" > scratch/$name.log 2>&1
rc=$?
end=$(date +%s.%N)
echo "rc $rc wall $(echo "$end - $start" | bc)" >> scratch/$name.log
python scratch/summ.py runs/$name >> scratch/$name.log
tail -n 12 scratch/$name.log
