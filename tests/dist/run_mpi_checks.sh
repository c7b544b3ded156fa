#!/bin/sh
# The mpirun checks of issue #10 on the built moreflow binary (ctest entries "dist: mpirun ..."
# from dist/CMakeLists.txt):
#   run_mpi_checks.sh CHECK MOREFLOW MPIEXEC WORKDIR
# CHECK: vq-bit-identity   2 ranks == 1 process with --accumulate 2 (train-vq checkpoint bytes)
#        flow-bit-identity the same for train-flow
#        resume-2-to-1     2 ranks stopped at step 2, resumed by 1 process --accumulate 2 ==
#                          an uninterrupted --accumulate 2 run (train-vq)
#        dead-rank-hang    rank 1 stops answering at step 2: rank 0 names it and the job ends
#                          nonzero within the bound (--comm-timeout 5)
#        dead-rank-exit    rank 1 exits at step 2: the job ends nonzero within the bound
# Loopback only, one thread per rank; as root it adds --allow-run-as-root. Exit 77: skipped.
set -eu
check=$1 mf=$2 mpiexec=$3 work=$4
rm -rf "$work"
mkdir -p "$work"
cd "$work"
export OMP_WAIT_POLICY=PASSIVE
# OpenMPI's own allocations are reported as leaks under LeakSanitizer (MF_SANITIZED builds)
export ASAN_OPTIONS="${ASAN_OPTIONS:+$ASAN_OPTIONS:}detect_leaks=0"
root_flag=""
[ "$(id -u)" = 0 ] && root_flag="--allow-run-as-root"
mpirun2() {
  "$mpiexec" -np 2 $root_flag --oversubscribe --mca btl self,tcp --mca btl_tcp_if_include lo \
    --mca oob_tcp_if_include lo -x OMP_WAIT_POLICY -x ASAN_OPTIONS -x MF_DIST_TEST_FAIL "$@"
}
export MF_DIST_TEST_FAIL="${MF_DIST_TEST_FAIL:-}"
if ! mpirun2 true >mpirun-probe.log 2>&1; then
  echo "SKIP: mpirun -np 2 does not start here:"; cat mpirun-probe.log; exit 77
fi

# a small human dataset (6 synthesised clips) and tiny configs
"$mf" synth --clips 6 --seconds 4 --seed 3 --out synth >synth.log 2>&1
"$mf" prepare --source synth --character human --split ratio=0.2:0.6:0.2,seed=1 --keep all --quiet \
  --out human.mfd >prepare.log 2>&1
cat >vq.json <<'JSON'
{"name": "mpi-check", "arch": {"nb_code": 32, "code_dim": 8, "width": 16, "depth": 1, "down_t": 2, "stride_t": 2},
 "train": {"batch": 8, "iterations": 4, "window": 16, "lr": 1e-3, "warmup": 1, "milestones": [3], "log_every": 1,
           "checkpoint_every": 2, "seed": 7, "eval_stride": 16}}
JSON
cat >flow.json <<'JSON'
{"name": "mpi-check", "arch": {"d_model": 16, "layers": 1, "heads": 2, "d_ff": 32, "dropout": 0.1},
 "train": {"iterations": 4, "batch": 8, "coupling": "ot", "coupling_k": 12, "lr": 1e-3, "min_lr": 1e-4, "warmup": 1,
           "alpha": 0.2, "p_mask": 0.2, "reverse": true, "window_stride": 8, "seed": 5, "log_every": 1,
           "checkpoint_every": 2}}
JSON
vq() { "$mf" train-vq --dataset human.mfd --config vq.json --threads 1 --window-stride 8 "$@"; }
same() {
  if cmp "$1" "$2"; then echo "OK: $1 == $2"; else echo "FAIL: $1 and $2 differ"; exit 1; fi
}

case "$check" in
vq-bit-identity)
  mpirun2 "$mf" train-vq --dataset human.mfd --config vq.json --threads 1 --window-stride 8 --out ranks2 >ranks2.log 2>&1 \
    || { cat ranks2.log; exit 1; }
  vq --accumulate 2 --out acc2 >acc2.log 2>&1 || { cat acc2.log; exit 1; }
  same ranks2/checkpoints/latest.mfckpt acc2/checkpoints/latest.mfckpt
  same ranks2/checkpoints/step_00000002.mfckpt acc2/checkpoints/step_00000002.mfckpt
  grep -q "data parallel: MPI" ranks2.log || { echo "FAIL: no data-parallel line"; cat ranks2.log; exit 1; }
  ;;
flow-bit-identity)
  vq --out tok >tok.log 2>&1 || { cat tok.log; exit 1; }
  flow_args="--source-tokenizer tok --target-tokenizer tok --source-data human.mfd --target-data human.mfd
             --config flow.json --threads 1"
  mpirun2 "$mf" train-flow $flow_args --out ranks2 >ranks2.log 2>&1 || { cat ranks2.log; exit 1; }
  "$mf" train-flow $flow_args --accumulate 2 --out acc2 >acc2.log 2>&1 || { cat acc2.log; exit 1; }
  same ranks2/checkpoints/latest.mfckpt acc2/checkpoints/latest.mfckpt
  ;;
resume-2-to-1)
  vq --accumulate 2 --out acc2 >acc2.log 2>&1 || { cat acc2.log; exit 1; }
  mpirun2 "$mf" train-vq --dataset human.mfd --config vq.json --threads 1 --window-stride 8 --stop-after 2 --out mixed \
    >mixed1.log 2>&1 || { cat mixed1.log; exit 1; }
  vq --accumulate 2 --resume --out mixed >mixed2.log 2>&1 || { cat mixed2.log; exit 1; }
  grep -q "resuming from" mixed2.log || { echo "FAIL: did not resume"; cat mixed2.log; exit 1; }
  same mixed/checkpoints/latest.mfckpt acc2/checkpoints/latest.mfckpt
  ;;
dead-rank-hang | dead-rank-exit)
  mode=${check#dead-rank-}
  start=$(date +%s)
  set +e
  MF_DIST_TEST_FAIL="1:2:$mode" mpirun2 "$mf" train-vq --dataset human.mfd --config vq.json --threads 1 \
    --window-stride 8 --comm-timeout 5 --out dead >dead.log 2>&1
  rc=$?
  set -e
  took=$(( $(date +%s) - start ))
  cat dead.log
  [ "$rc" != 0 ] || { echo "FAIL: the job exited 0"; exit 1; }
  [ "$took" -le 60 ] || { echo "FAIL: took $took s (bound 60 s)"; exit 1; }
  if [ "$mode" = hang ]; then
    grep -q "rank 0: no reply from rank 1 within 5 s at step 2; stopping" dead.log || { echo "FAIL: no message"; exit 1; }
  fi
  echo "OK: exit $rc after $took s"
  ;;
*) echo "unknown check $check"; exit 2 ;;
esac
