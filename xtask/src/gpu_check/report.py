"""gpu-check's helper for run.sh (standard library only: the GPU machine may have no numpy).

  report.py npy-diff GOT.npy WANT.npy   max |got - want| of two float32 .npy arrays of one shape
  report.py train-rate LOG.jsonl SKIP   steps/s over train_log.jsonl's steps after the first SKIP
  report.py schedule STEPS_PER_S        hours for the paper's schedule at that rate
  report.py bench BENCH.json            stages.tsv rows for bench models' latencies and ratio
  report.py summary OUT                 the table of OUT/stages.tsv, printed and written as OUT/results.json
"""
import array, ast, json, math, os, sys

# The paper's schedule: 30 epochs of VOID's ~47k training triplets at batch 4.
EPOCHS, TRIPLETS, BATCH = 30, 47_000, 4


def read_npy(path):
    with open(path, "rb") as f:
        if f.read(6) != b"\x93NUMPY":
            sys.exit(f"{path}: not a .npy file")
        major = f.read(2)[0]
        n = int.from_bytes(f.read(2 if major == 1 else 4), "little")
        header = ast.literal_eval(f.read(n).decode("latin1"))
        if header["descr"] != "<f4" or header.get("fortran_order"):
            sys.exit(f"{path}: {header['descr']} (fortran {header.get('fortran_order')}), expected little-endian float32")
        data = array.array("f")
        data.frombytes(f.read())
        if sys.byteorder != "little":
            data.byteswap()
        return tuple(header["shape"]), data


def npy_diff(got, want):
    (gs, g), (ws, w) = read_npy(got), read_npy(want)
    if gs != ws:
        sys.exit(f"shapes differ: {got} {gs}, {want} {ws}")
    print(f"{max((abs(a - b) for a, b in zip(g, w)), default=0.0):.3e}")


def train_rate(log, skip):
    steps = [json.loads(l) for l in open(log) if l.strip()]
    timed = steps[int(skip):] or steps
    busy = sum(sum(r["time"].get(k, 0.0) for k in ("loading_s", "forward_s", "backward_s", "optimizer_s")) for r in timed)
    if not timed or busy <= 0:
        sys.exit(f"{log}: no timed steps")
    print(f"{len(timed) / busy:.3f}")


def schedule(rate):
    steps = EPOCHS * math.ceil(TRIPLETS / BATCH)
    print(f"{steps / float(rate) / 3600:.1f}")


def bench(path):
    b = json.load(open(path))
    for e in b["bench"]["entries"]:
        print(f"forward {e['variant']}\tok\t{e['median_ms']:.2f}\tms median at {b['bench']['height']}x{b['bench']['width']} (HxW), batch 1 "
              f"(min {e['min_ms']:.2f}, max {e['max_ms']:.2f}; {e['parameters']} parameters)")
    if "ratio_forward" in b:
        print(f"Struct-MDC / KBNet\tok\t{b['ratio_forward']:.3f}\tforward ratio; {b['ratio_with_sketch']:.3f} with the CPU sketch "
              f"({b['sketch_ms']:.2f} ms; paper, TITAN V: 2.08)")


def summary(out):
    rows = []
    for line in open(os.path.join(out, "stages.tsv")):
        if line.strip():
            stage, status, value, note = (line.rstrip("\n").split("\t") + ["", "", "", ""])[:4]
            rows.append({"stage": stage, "status": status, "value": value, "note": note})
    devices = open(os.path.join(out, "devices.txt")).read() if os.path.exists(os.path.join(out, "devices.txt")) else ""
    result = {"devices": devices.strip().splitlines(), "stages": rows,
              "passed": all(r["status"] in ("ok", "skipped") for r in rows)}
    with open(os.path.join(out, "results.json"), "w") as f:
        json.dump(result, f, indent=2)
        f.write("\n")
    w = [max([len(h)] + [len(r[k]) for r in rows]) for h, k in (("stage", "stage"), ("status", "status"), ("value", "value"))]
    print("\n%-*s  %-*s  %-*s  %s" % (w[0], "stage", w[1], "status", w[2], "value", "what"))
    print("%s  %s  %s  %s" % ("-" * w[0], "-" * w[1], "-" * w[2], "-" * 4))
    for r in rows:
        print("%-*s  %-*s  %-*s  %s" % (w[0], r["stage"], w[1], r["status"], w[2], r["value"], r["note"]))
    print(f"\nresults: {os.path.join(out, 'results.json')}")


if __name__ == "__main__":
    cmd, args = sys.argv[1], sys.argv[2:]
    {"npy-diff": npy_diff, "train-rate": train_rate, "schedule": schedule, "bench": bench, "summary": summary}[cmd](*args)
