#!/bin/bash
# usage: experiments/r2.sh NAME [extra args...]  -- runs the V4 base plus extra args, log in experiments/logs2/NAME.log
name=$1; shift
cd "$(dirname "$0")/.."
export TI_SKIP_VERSION_CHECK=ON PYTHONPATH="$PWD"
V4="--duration 40 --skip-s 8 --crater-cm 1.5 --crater-depth-cm 0.2 --seed 1 --set rules.vector_gravity=true --set material.saltation_cm=0.6 --set rules.flow_exponent=2 --set rules.inertia=2.0"
python experiments/stage2_helicoid.py $V4 "$@" > experiments/logs2/$name.log 2>&1
echo "== $name: $*"
grep -E "^(step|foot|stepq|foot share)" experiments/logs2/$name.log | sed -E 's/omega fit [^;]*; //'
