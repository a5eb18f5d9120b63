#!/bin/bash
# diagnose with and without --speed-kmh on simulated drives: seeds 301-306, class B, 10-30 km/h
B=${B:-target/release/bumpstop}
for s in 301 302 303 304 305 306; do
  v=$(( 10 + (s % 3) * 10 )); parts=("spring:RR:0.7" "damper:FL:0.6" "tire:FR:0.7" "none" "spring:FL:0.8" "none"); p=${parts[$((s-301))]}
  f=""
  if [ "$p" != none ]; then IFS=: read c k r <<< "$p"; f=$'[[faults]]\ncomponent = "'$c$'"\ncorner = "'$k$'"\nratio = '$r; fi
  printf 'speed_kmh = %s\nduration_s = 120.0\n%s\n[road]\nclass = "B"\nseed = %s\n[camera]\nmode = "projected"\n[imu]\nprofile = "consumer"\nseed = %s\n' $v "$f" $s $((s+10000)) > d$s.toml
  $B sim --scenario d$s.toml --no-bus --record d$s.mcap > /dev/null 2>&1
  $B diagnose --input d$s.mcap --speed-kmh $v --json > given$s.json 2>/dev/null
  $B diagnose --input d$s.mcap --json > recorded$s.json 2>/dev/null
  python3 - $s $v "$p" <<'PY'
import json,sys
s,v,p=sys.argv[1:]
g=json.load(open(f'given{s}.json')); r=json.load(open(f'recorded{s}.json'))
def row(x): return (x['verdict'], x['component'], x['corner'], x['ratio'])
print(s, v, p, 'given', row(g), 'recorded', row(r), 'speed', round(r['speed']['kmh'],5), r['speed']['range_kmh'], 'fitted', round(r['speed']['fitted_kmh'],3), r['speed']['disagrees'], 'dratio', None if g['ratio'] is None else abs(g['ratio']-r['ratio']))
PY
done
