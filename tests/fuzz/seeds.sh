#!/usr/bin/env bash
# seeds.sh NAME OUT [SHARED]: writes the seed corpus of harness NAME into the
# folder OUT: the bundled models and mappings, small hand-written files of
# each format, and, where the shared data folder exists (SHARED, default
# ../shared beside the source tree), the start of every real file of that
# format (the first rows only: a seed should be small so that mutations are
# fast). Parts of a multi-file input are separated by a NUL byte
# (tests/fuzz/fuzz_util.h).
set -euo pipefail
NAME=$1
OUT=$2
SRC=$(cd "$(dirname "$0")/../.." && pwd)
SHARED=${3:-$SRC/../shared}
DATA=$SHARED/data
[ -d "$DATA" ] || DATA=""
mkdir -p "$OUT"
ROWS=12   # data rows kept from a real file
# Each seed a file of its own (a function at the end of a pipeline runs in a
# subshell, so the name cannot come from a counter).
seed() { cat > "$(mktemp "$OUT/seed-XXXXXXXX")"; }
nul() { printf '\0'; }

# A Motion-BIDS recording of the lower body's seven sensors (ACC, GYR, MAG,
# DQ, DV), built here so that the body harness has a recording that loads.
lower_channels() {
  printf 'name\tcomponent\ttype\ttracked_point\tunits\tsampling_frequency\n'
  for s in pelvis_imu r_upper_leg_imu r_lower_leg_imu r_foot_imu l_upper_leg_imu l_lower_leg_imu l_foot_imu; do
    for a in x y z; do printf '%s_ACC_%s\t%s\tACCEL\t%s\tm/s^2\t60\n' $s $a $a $s; done
    for a in x y z; do printf '%s_GYR_%s\t%s\tGYRO\t%s\trad/s\t60\n' $s $a $a $s; done
    for a in x y z; do printf '%s_MAG_%s\t%s\tMAGN\t%s\tarbitrary\t60\n' $s $a $a $s; done
    for a in w x y z; do printf '%s_DQ_%s\t%s\tDELTAQ\t%s\tn/a\t60\n' $s $a $a $s; done
    for a in x y z; do printf '%s_DV_%s\t%s\tDELTAV\t%s\tm/s\t60\n' $s $a $a $s; done
  done
}
lower_motion() {
  for k in 0 1 2 3; do
    line=""
    for s in 1 2 3 4 5 6 7; do
      line="$line	0.0$k	-0.1	9.81	0.001	0.002	-0.0$k	0.3	0.1	0.4	1	0	0	0	0	0	0.1635"
    done
    printf '%s\n' "${line#	}"
  done
}
lower_json='{"TaskName": "walk", "SamplingFrequency": 60, "RecordingDuration": 0.0667}'
one_sensor() {
  printf 'name\tcomponent\ttype\ttracked_point\tunits\n'
  printf 'a_x\tx\tACCEL\timu\tg\na_y\ty\tACCEL\timu\tg\na_z\tz\tACCEL\timu\tg\n'
  printf 'g_x\tx\tGYRO\timu\tdeg/s\ng_y\ty\tGYRO\timu\tdeg/s\ng_z\tz\tGYRO\timu\tdeg/s\n'
  printf 't\tn/a\tLATENCY\tn/a\ts\n'
  nul; printf '{"SamplingFrequency": 100.5}'; nul
  printf '0\t0\t1\t0.5\t-0.5\t1e-3\t0\n0.01\t0.02\t0.99\t0.4\t-0.4\t2e-3\tn/a\r\n'
}

# Real Motion-BIDS recordings: channels, json and the first rows.
real_recordings() {
  [ -n "$DATA" ] || return 0
  find "$DATA" -name '*_motion.tsv' | sort | while read -r m; do
    stem=${m%_motion.tsv}
    [ -f "${stem}_channels.tsv" ] && [ -f "${stem}_motion.json" ] || continue
    { cat "${stem}_channels.tsv"; nul; cat "${stem}_motion.json"; nul; head -n $ROWS "$m"; } | seed
  done
}
mtm_files() { [ -n "$DATA" ] && find "$DATA" -path '*rawimu*' -name '*.txt' | sort; }

case $NAME in
body)
  for f in "$SRC"/models/*.json; do seed < "$f"; done
  printf '%s' '{"name": "s", "segments": [{"name": "a", "radius": 0.1}, {"name": "b"}], "joints": [{"name": "j", "parent": "a", "child": "b", "parent_offset": [0, 0, -0.4], "child_offset": [0, 0, 0.01], "type": "hinge", "axis": [0, 1e-3, 1]}], "sensors": [{"name": "i", "segment": "b", "offset": [0.03, 0, -0.2], "orientation": [0.5, 0.5, -0.5, 0.5], "orientation_sigma": 0.05, "offset_sigma": 0.01}]}' | seed
  ;;
recording)
  { lower_channels; nul; printf '%s' "$lower_json"; nul; lower_motion; } | seed
  one_sensor | seed
  real_recordings
  ;;
recording_body)
  { lower_channels; nul; printf '%s' "$lower_json"; nul; lower_motion; } | seed
  { lower_channels; nul; printf '%s' "$lower_json"; nul; lower_motion; nul; cat "$SRC/models/lower_body.json"; } | seed
  { one_sensor; nul; printf '%s' '{"name": "one", "segments": [{"name": "s"}], "joints": [], "sensors": [{"name": "imu", "segment": "s", "offset": [0, 0, 0], "orientation": [1, 0, 0, 0]}]}'; } | seed
  real_recordings
  ;;
table)
  printf 'time\tpelvis.px\tpelvis.py\tpelvis.pz\tpelvis.qw\tpelvis.qx\tpelvis.qy\tpelvis.qz\n0\t0\t0\t0.95\t1\t0\t0\t0\n0.10000000000000001\t0.12\t0.001\t0.951\t0.99998\t0\t0.0063\t0\n' | seed
  printf '\xef\xbb\xbftime\tr_knee.flexion\tr_knee.abduction\tr_knee.rotation\r\n0\tnan\t-inf\t1e-300\r\n1\tn/a\t-0\t0x1p3\r\n' | seed
  printf 'a\n' | seed
  ;;
noise)
  printf '{\n  "gyro_density": 0.00017453292519943296,\n  "acc_density": 0.0019620000000000002,\n  "dyn_q": 0.00017453292519943296,\n  "dyn_v": 0.002,\n  "dyn_p": 0.0001,\n  "placement_pos": 0.01,\n  "placement_ori": 0.034906585039886591,\n  "hinge": 0.02,\n  "init_inclination": 0.017453292519943295,\n  "init_heading": 0.17453292519943295,\n  "init_pos": 0.01,\n  "init_vel": 0.05,\n  "gyro_bias": 0.017453292519943295,\n  "gyro_bias_still": 0.00087266462599716477,\n  "mean_acc": 0.3,\n  "mean_acc_dyn": 0.05,\n  "mean_acc_tau": 2,\n  "rel_ori": 0.3490658503988659\n}\n' | seed
  printf '{"_comment": "Allan", "source": "mocap allan", "gyro_density": 1e-4, "acc_density": 2e-3}' | seed
  ;;
mapping)
  for f in "$SRC"/models/mappings/*; do seed < "$f"; done
  printf '# a comment\nid sensor\n00B40B91 pelvis\n_00B40C3C=femur_r_imu\n' | seed
  ;;
bvh)
  printf 'HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n\tJOINT Knee\n\t{\n\t\tOFFSET 0 -40 0\n\t\tCHANNELS 3 Zrotation Xrotation Yrotation\n\t\tEnd Site\n\t\t{\n\t\t\tOFFSET 0 -40 0\n\t\t}\n\t}\n}\nMOTION\nFrames: 2\nFrame Time: 0.0333333\n0 90 0 0 0 0 10 0 0\n1 90 0 0 0 0 20 0 0\n' | seed
  if [ -n "$DATA" ]; then
    find "$DATA" -name '*.bvh' | sort | while read -r b; do
      awk -v rows=$ROWS '/^Frames:/ {print "Frames: " rows; next} m && ++k > rows+1 {exit} /^MOTION/ {m=1} {print}' "$b" | seed
    done
  fi
  ;;
sto)
  printf 'DataRate=100\nDataType=Quaternion\nversion=3\nOpenSimVersion=4.5\nendheader\ntime\tpelvis_imu\tfemur_r_imu\n0\t1,0,0,0\t0.5,0.5,0.5,0.5\n0.01\t0.70710678118654757,0,0,0.70710678118654757\t1,0,0,0\n' | seed
  printf '\nDataRate=100.000000\nDataType=Quaternion\nversion=3\nOpenSimVersion=4.2\nendheader\ntime\ttorso_imu\ttibia_r_imu\n417\t1,0,0,0\t0,1,0,0\r\n417.01\t1,0,0,0\t0,0,1,0\n\n' | seed
  ;;
mtmanager)
  printf '// Update Rate: 100.0Hz\n// DeviceId: AAAA\nPacketCounter\tSampleTimeFine\tAcc_X\tAcc_Y\tAcc_Z\tGyr_X\tGyr_Y\tGyr_Z\tdq_W\tdq_X\tdq_Y\tdq_Z\tdv[1]\tdv[2]\tdv[3]\n65534\t\t0\t0\t9.8\t0\t0\t0\t1\t0\t0\t0\t0\t0\t0.098\n65535\t\t0\t0\t9.8\t0\t0\t0\t1\t0\t0\t0\t0\t0\t0.098\n1\t\t0\t0\t9.8\t0\t0\t0\t1\t0\t0\t0\t0\t0\t0.098\n' | seed
  # Two devices that start on different sides of a wrap.
  { printf '// Update Rate: 100.0Hz\nPacketCounter,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n65533,0,0,9.8,0,0,0\n65534,0,0,9.8,0,0,0\n65535,0,0,9.8,0,0,0\n0,0,0,9.8,0,0,0\n'; nul
    printf '// Update Rate: 100.0Hz\nPacketCounter,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n0,0,0,9.8,0,0,0\n1,0,0,9.8,0,0,0\n2,0,0,9.8,0,0,0\n'; } | seed
  prev=""
  for f in $(mtm_files); do
    head -n $((ROWS + 6)) "$f" | seed
    [ -n "$prev" ] && { head -n $((ROWS + 6)) "$prev"; nul; head -n $((ROWS + 6)) "$f"; } | seed
    prev=$f
  done
  ;;
dot)
  printf 'sep=,\nDeviceTag:,AAAA,,,\nOutputRate:,60Hz,,,\nFilter Profile:,General,,,\nXsens DOT, Copyright 2021 Movella\n\nPacketCounter,SampleTimeFine,Quat_W,Quat_X,Quat_Y,Quat_Z,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z,Mag_X,Mag_Y,Mag_Z\n1,0,1,0,0,0,0,0,9.8,10,20,30,0.3,0.1,0.4\n2,16667,1,0,0,0,0,0,9.8,10,20,30,0.3,0.1,0.4\n3,33333,1,0,0,0,0,0,9.8,10,20,30,0.3,0.1,0.4\n' | seed
  printf 'DeviceTag:,BBBB\n\nPacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z\n1,0,0,0,9.8,0,0,0\n2,10001,0,0,9.8,0,0,0\n' | seed
  { printf 'PacketCounter,SampleTimeFine,dq_W,dq_X,dq_Y,dq_Z,dv[1],dv[2],dv[3]\n10,0,1,0,0,0,0,0,0.16\n11,16667,1,0,0,0,0,0,0.16\n'; nul
    printf 'PacketCounter,SampleTimeFine,dq_W,dq_X,dq_Y,dq_Z,dv[1],dv[2],dv[3]\n11,16667,1,0,0,0,0,0,0.16\n12,33334,1,0,0,0,0,0,0.16\n'; } | seed
  ;;
manifest)
  printf 'recording\tbody\trate\tsolver\tnoise\n# a comment\nsub-01/a_motion.tsv\tlower_body\t60\tgn\tmtw\n\nsub-02/a_motion.tsv\tmodels/b.json\t\tceres-al\tn.json\n' | seed
  printf 'body\trecording\nfull_body\t/abs/x_tracksys-imu_motion.tsv\nfull_body\t/abs/y/x_tracksys-imu_motion.tsv\n' | seed
  printf '\x01recording\nr_motion.tsv\n' | seed
  ;;
*)
  echo "seeds.sh: unknown harness '$NAME'" >&2
  exit 2
  ;;
esac
