#!/usr/bin/env bash
# structmdc gpu-check, made by `cargo xtask gpu-check`: runs this bundle's CUDA binary on a machine with
# a GPU. Needs no Rust and no network: a CUDA libtorch 2.11.0 ($LIBTORCH, a folder with lib/, else the
# torch wheel that python3 imports, e.g. PyTorch 2.11.0+cu130), bash and coreutils; python3 for the
# parity numbers, the table and results.json (report.py, standard library only).
#
# Stages: the device check (structmdc devices); the parity fixtures on CUDA (import, complete --device
# cuda, <= 1e-4 m against the authors' outputs, TF32 off); a short training run with validation passes
# and an evaluation on CUDA (data/small); training throughput and peak GPU memory at the paper's
# networks, batch 4 and 448x608 crops (data/paper), with the paper's schedule extrapolated; forward
# latency of KBNet and Struct-MDC at 448x608, batch 1 (bench models). Everything stays under
# GPU_CHECK_BUDGET_S (570 s): each stage gets at most what is left.
#
# Usage: tar -xzf bundle.tar.gz && structmdc-gpu-check/run.sh        (results in structmdc-gpu-check/results)
# Exit status: 0 every stage passed; 1 a stage failed; 3 no CUDA device (it stops at the device check);
# 4 no CUDA libtorch found, or the binary cannot load it.
#
# GPU_CHECK_DEVICE=cpu rehearses every stage on the CPU (`cargo xtask gpu-check --rehearse`: the script
# itself checked where there is no GPU), with GPU_CHECK_PAPER_STEPS and GPU_CHECK_BENCH_ITERS shortening
# the two long stages.
set -u
EXIT_NO_DEVICE=3
EXIT_NO_LIBTORCH=4
here=$(cd "$(dirname "$0")" && pwd)
out=${GPU_CHECK_OUT:-$here/results}
bundle=${GPU_CHECK_BUNDLE:-$here}
deadline=$(($(date +%s) + ${GPU_CHECK_BUDGET_S:-570}))
bin=$here/structmdc
fx=$here/fixtures/official-small
py=$(command -v python3 || command -v python || true)
dev=${GPU_CHECK_DEVICE:-cuda}
paper_steps=${GPU_CHECK_PAPER_STEPS:-40}
bench_iters=${GPU_CHECK_BENCH_ITERS:-30}
mkdir -p "$out"
# Only the folders this script makes are cleared: --out folders must not hold an earlier run.
for d in ckpt parity train-small eval-small train-paper; do rm -rf "${out:?}/$d"; done
: >"$out/stages.tsv"
failed=0

say() { echo "gpu-check: $*" >&2; }
stage() { echo >&2; say "== $*"; }
# record STAGE STATUS VALUE NOTE: one row of the table (stages.tsv, read by report.py).
record() {
    printf '%s\t%s\t%s\t%s\n' "$1" "$2" "$3" "$4" >>"$out/stages.tsv"
    if [ "$2" = fail ]; then failed=1; fi
}
# limited SECONDS LOG CMD...: CMD with at most SECONDS (fewer when the deadline is nearer), its output
# shown and kept in LOG; returns CMD's status (124: out of time).
limited() {
    local limit=$1 log=$2 left
    shift 2
    left=$((deadline - $(date +%s)))
    if [ "$left" -lt "$limit" ]; then limit=$left; fi
    if [ "$limit" -le 5 ]; then
        echo "skipped: the check's time budget is spent" | tee "$log" >&2
        return 124
    fi
    local rc
    if command -v timeout >/dev/null; then
        timeout "$limit" "$@" 2>&1 | tee "$log" >&2
        rc=${PIPESTATUS[0]}
    else
        "$@" 2>&1 | tee "$log" >&2
        rc=${PIPESTATUS[0]}
    fi
    return "$rc"
}
finish() {
    if [ -n "$py" ]; then
        "$py" "$here/report.py" summary "$out" || say "report.py failed; the raw rows are in $out/stages.tsv"
    else
        say "no python3: no table or results.json; the rows are in $out/stages.tsv"
        cat "$out/stages.tsv" >&2
    fi
    exit "$1"
}

stage "[1/5] the CUDA libtorch and the device check (structmdc devices)"
lib=""
if [ -n "${LIBTORCH:-}" ]; then
    lib=$LIBTORCH/lib
    from="LIBTORCH=$LIBTORCH"
elif [ -n "$py" ] && tdir=$("$py" -c 'import torch,os;print(os.path.dirname(torch.__file__))' 2>/dev/null); then
    lib=$tdir/lib
    from="the torch $("$py" -c 'import torch;print(torch.__version__)' 2>/dev/null) of $py"
fi
if [ -z "$lib" ] || [ ! -e "$lib/libtorch_cuda.so" ]; then
    say "no CUDA libtorch found: set LIBTORCH to a CUDA libtorch 2.11.0 (a folder with lib/libtorch_cuda.so), or run with a python3 that imports torch 2.11.0+cu130"
    record libtorch fail "-" "no lib/libtorch_cuda.so (${lib:-nothing found})"
    finish $EXIT_NO_LIBTORCH
fi
say "libtorch: $lib ($from)"
export LD_LIBRARY_PATH=$lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
missing=$(ldd "$bin" 2>&1 | grep 'not found' || true)
if [ -n "$missing" ]; then
    say "the binary's libraries are not all found with LD_LIBRARY_PATH=$lib:"
    echo "$missing" >&2
    record libtorch fail "-" "ldd: $(echo "$missing" | awk '{print $1}' | tr '\n' ' ')"
    finish $EXIT_NO_LIBTORCH
fi
record libtorch ok "-" "$lib"
"$bin" devices >"$out/devices.txt" 2>"$out/devices.err"
rc=$?
cat "$out/devices.txt" "$out/devices.err" >&2
line=$(grep '^cuda:' "$out/devices.txt" || echo "cuda: (no line; exit $rc)")
case "$line" in
"cuda: available in this build, "*)
    n=${line#cuda: available in this build, }
    n=${n%% *}
    ;;
"cuda: not in this build")
    say "the binary runs but libtorch's CUDA backend is not loaded ($line): is $lib a CUDA libtorch?"
    record devices fail "-" "$line"
    finish $EXIT_NO_LIBTORCH
    ;;
*)
    say "the binary does not run here (structmdc devices exited $rc; $out/devices.err above)"
    record devices fail "-" "structmdc devices exited $rc"
    finish $EXIT_NO_LIBTORCH
    ;;
esac
if [ "$dev" = cpu ]; then
    say "rehearsal: every stage runs on the CPU (GPU_CHECK_DEVICE=cpu); $n CUDA device(s) here"
    record devices rehearsal "$n" "$line; the stages below ran on the CPU"
elif [ "$n" = 0 ]; then
    say "no CUDA device: N=0; the bundle is at $bundle (carry it to a machine with a GPU and run run.sh there)"
    record devices stopped 0 "$line"
    finish $EXIT_NO_DEVICE
else
    gpu=$(command -v nvidia-smi >/dev/null && nvidia-smi --query-gpu=name,driver_version --format=csv,noheader 2>/dev/null | head -n 1)
    record devices ok "$n" "${gpu:-nvidia-smi not found}"
fi

# TF32 off for everything that follows: the parity bound is float32's, and tch has no setter for
# libtorch's allow_tf32 flags; NVIDIA_TF32_OVERRIDE=0 is cuBLAS' and cuDNN's own switch.
export NVIDIA_TF32_OVERRIDE=0

stage "[2/5] parity on $dev: the authors' checkpoints imported, completed on cpu and $dev, against their outputs"
mkdir -p "$out/ckpt" "$out/parity"
if limited 60 "$out/parity/import-struct-mdc.log" "$bin" import --from struct-mdc --depth "$fx/structmdc_depth_model.pth" --out "$out/ckpt/struct-mdc" &&
    limited 60 "$out/parity/import-kbnet.log" "$bin" import --from kbnet --depth "$fx/kbnet_depth_model.pth" --out "$out/ckpt/kbnet" \
        --min-pool-sizes 3,5 --max-pool-sizes 3,7,9; then
    for on in $(echo cpu "$dev" | tr ' ' '\n' | sort -u); do
        for net in struct-mdc kbnet; do
            if [ $net = struct-mdc ]; then
                input=(--mesh-depth "$fx/mesh_depth.png")
                want=$fx/structmdc_output_depth.npy
            else
                input=(--sparse-depth "$fx/sparse_depth.png")
                want=$fx/kbnet_output_depth.npy
            fi
            got=$out/parity/$net-$on
            if limited 60 "$got.log" "$bin" complete --image "$fx/image.png" "${input[@]}" --validity "$fx/validity_map.png" \
                --intrinsics "$fx/K.txt" --checkpoint "$out/ckpt/$net" --out "$got.png" --npy --device "$on"; then
                if [ -z "$py" ]; then
                    record "parity $net $on" skipped "-" "no python3 to compare $got.npy with $want"
                elif d=$("$py" "$here/report.py" npy-diff "$got.npy" "$want"); then
                    if "$py" -c "import sys; sys.exit(0 if float('$d') <= 1e-4 else 1)"; then
                        record "parity $net $on" ok "$d" "max |diff| m vs the authors' output (<= 1e-4)"
                    else
                        record "parity $net $on" fail "$d" "max |diff| m vs the authors' output, over 1e-4"
                    fi
                else
                    record "parity $net $on" fail "-" "could not compare $got.npy"
                fi
            else
                record "parity $net $on" fail "-" "complete failed: $got.log"
            fi
        done
    done
else
    record parity fail "-" "import failed: $out/parity/import-*.log"
fi

stage "[3/5] a short training run on $dev (5 steps, validation at the start and the end), then eval on $dev"
if limited 150 "$out/train-small.log" "$bin" train --config "$here/configs/small.json" --data "$here/data/small" \
    --out "$out/train-small" --device "$dev" --steps 5; then
    vals=$(wc -l <"$out/train-small/val_log.jsonl" 2>/dev/null || echo 0)
    rate=$(grep -o '([0-9.]* steps/s)' "$out/train-small.log" | grep -o '[0-9.]*' | head -n 1)
    if [ "$vals" -ge 1 ]; then
        record "train small" ok "${rate:-?}" "steps/s; 5 steps, $vals validation pass(es) on $dev (val_log.jsonl)"
    else
        record "train small" fail "${rate:-?}" "steps/s; no validation in val_log.jsonl"
    fi
    if limited 120 "$out/eval-small.log" "$bin" eval --data "$here/data/small" --checkpoints "$out/train-small" --device "$dev" \
        --out "$out/eval-small"; then
        record "eval small" ok "-" "test split of data/small on $dev: $out/eval-small"
    else
        record "eval small" fail "-" "$out/eval-small.log"
    fi
else
    record "train small" fail "-" "$out/train-small.log"
fi

stage "[4/5] training throughput on $dev: the paper's networks, batch 4, 448x608 crops, $paper_steps steps (configs/paper.json)"
mem_log=$out/train-paper-memory.csv
sampler=""
if [ "$dev" != cpu ] && command -v nvidia-smi >/dev/null; then
    # The GPU's memory in use every 200 ms while training runs (the CUDA context included).
    base=$(nvidia-smi --query-gpu=memory.used --format=csv,noheader,nounits 2>/dev/null | head -n 1)
    nvidia-smi --query-gpu=memory.used --format=csv,noheader,nounits -lms 200 >"$mem_log" 2>/dev/null &
    sampler=$!
fi
if limited 240 "$out/train-paper.log" "$bin" train --config "$here/configs/paper.json" --data "$here/data/paper" \
    --out "$out/train-paper" --device "$dev" --steps "$paper_steps"; then
    train_ok=1
else
    train_ok=0
fi
if [ -n "$sampler" ]; then kill "$sampler" 2>/dev/null; wait "$sampler" 2>/dev/null; fi
peak=$(sort -n "$mem_log" 2>/dev/null | tail -n 1)
if [ $train_ok = 1 ]; then
    warm=$((paper_steps > 10 ? 5 : 0))
    if [ -n "$py" ] && rate=$("$py" "$here/report.py" train-rate "$out/train-paper/train_log.jsonl" $warm); then
        record "train paper" ok "$rate" "steps/s at batch 4, 448x608, after $warm warm-up steps (train_log.jsonl)"
        record "paper schedule" ok "$("$py" "$here/report.py" schedule "$rate")" "hours for 30 epochs of ~47k VOID triplets at batch 4, at that rate"
    else
        rate=$(grep -o '([0-9.]* steps/s)' "$out/train-paper.log" | grep -o '[0-9.]*' | head -n 1)
        record "train paper" ok "${rate:-?}" "steps/s of the whole run (no python3 for the rate after the warm-up)"
    fi
else
    record "train paper" fail "-" "$out/train-paper.log"
fi
if [ -n "$peak" ]; then
    record "peak GPU memory" ok "$((peak - ${base:-0}))" "MiB above the idle GPU while training (nvidia-smi every 200 ms; $peak MiB in all)"
else
    record "peak GPU memory" skipped "-" "no nvidia-smi (or on the CPU)"
fi

stage "[5/5] forward latency at 448x608, batch 1, on $dev (bench models: KBNet and Struct-MDC in one run)"
if limited 180 "$out/bench.log" "$bin" bench models --device "$dev" --height 448 --width 608 --iters "$bench_iters" \
    --warmup $((bench_iters > 5 ? 5 : 1)) --json "$out/bench.json"; then
    if [ -n "$py" ]; then
        "$py" "$here/report.py" bench "$out/bench.json" >>"$out/stages.tsv" || record bench fail "-" "could not read $out/bench.json"
    else
        record bench ok "-" "$out/bench.log"
    fi
else
    record bench fail "-" "$out/bench.log"
fi
record "authors' networks" skipped "-" "their latency needs the authors' sources, which the bundle does not carry"

finish $failed
