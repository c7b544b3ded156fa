#!/usr/bin/env bash
# run_fuzzer.sh FUZZER SECONDS DICT SEED...: copies the seeds (files, or folders whose files are
# taken) into a fresh corpus folder, runs the libFuzzer binary FUZZER on it for SECONDS with the
# dictionary DICT ("-" for none) and the limits of docs/reliability.md, then removes the folder.
# The exit status is the fuzzer's (nonzero on a crash, leak, timeout or oversized allocation;
# the reproducer is left in the current folder as crash-*/leak-*/timeout-*/oom-*).
# Extra libFuzzer flags: MF_FUZZ_FLAGS (e.g. MF_FUZZ_FLAGS="-runs=1000000").
set -euo pipefail
if (($# < 4)); then
  echo "usage: run_fuzzer.sh FUZZER SECONDS DICT SEED..." >&2
  exit 2
fi
fuzzer=$1 seconds=$2 dict=$3
shift 3
tmp=${TMPDIR:-/tmp}
[[ -z ${TMPDIR:-} && -w /dev/shm ]] && tmp=/dev/shm  # in memory: the corpus is rewritten all the time
corpus=$(mktemp -d "$tmp/mf_corpus.XXXXXX")
trap 'rm -rf "$corpus"' EXIT
for s in "$@"; do
  if [[ -d $s ]]; then
    find "$s" -maxdepth 1 -type f -exec cp {} "$corpus"/ \;
  else
    cp "$s" "$corpus"/
  fi
done
flags=(-max_total_time="$seconds" -timeout=10 -rss_limit_mb=2048 -malloc_limit_mb=512 -print_final_stats=1)
[[ $dict != - ]] && flags+=(-dict="$dict")
# shellcheck disable=SC2086
"$fuzzer" "${flags[@]}" ${MF_FUZZ_FLAGS:-} "$corpus"
