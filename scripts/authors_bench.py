"""The authors' training step timed as `structmdc bench train` times ours (never needed by the tests).

Their classes at the paper's widths (`train_void.sh` / KBNet's `train_kbnet_void.sh`): Struct-MDC
(url-kaist/Struct-MDC `Struct-MDC_src/src`) for P+L+M+R, KBNet (alexklwong/calibrated-backprojection-network
`src`) for P, their ResNet-18 pose network. One step is their inner loop: outlier removal, the depth
forward, one pose pass per neighbour, `compute_loss` (weights 0.15 / 0.95 / 2.0 / 2.0), `zero_grad`,
`backward`, `step` of one Adam. On a synthetic batch shaped as ours (a textured plane, 150 features on a
grid, for Struct-MDC a mesh depth over the central 95% of each side). Each variant runs in its own
process, so its peak RSS (`ru_maxrss`) is its own.

usage: python scripts/authors_bench.py STRUCTMDC_SRC KBNET_SRC [--batch 4] [--height 448] [--width 608]
       [--iters 3] [--warmup 1] [--threads 2] [--variants P P+L+M+R] [--forward]

--forward times their inference instead (`structmdc bench models`' counterpart): the depth network alone in
eval mode under `no_grad`, on the batch's first sample unless --batch is given, median of --iters passes.
"""
import argparse, json, resource, subprocess, sys, time, types

import numpy as np


def batch_inputs(torch, b, h, w, mesh):
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    plane = 1.0 / (0.3 + 0.6 * xx / w + 0.4 * yy / h)

    def image(shift):
        out = np.zeros((b, 3, h, w))
        for i in range(b):
            x = xx + shift + 13.0 * i
            for c in range(3):
                out[i, c] = 0.5 + 0.3 * np.sin(x / (5.0 + c)) * np.cos(yy / (7.0 + 2.0 * c)) + 0.15 * np.sin((x + 2.0 * yy) / 11.0)
        return torch.from_numpy(out.astype(np.float32))

    gx, gy = 15, 10
    sx, sy = w // (gx + 1), h // (gy + 1)
    feature = (xx % sx == sx // 2) & (yy % sy == sy // 2) & (xx // sx < gx) & (yy // sy < gy)
    hull = (xx >= w // 40) & (xx < w - w // 40) & (yy >= h // 40) & (yy < h - h // 40)
    rep = lambda a: torch.from_numpy(np.repeat(a[None, None].astype(np.float32), b, 0))
    sparse, validity = rep(np.where(feature, plane, 0)), rep(feature.astype(np.float64))
    depth = rep(np.where(hull, plane, 0)) if mesh else sparse
    f = 0.8 * w
    K = torch.tensor([[f, 0, w / 2], [0, f, h / 2], [0, 0, 1]], dtype=torch.float32)[None].repeat(b, 1, 1)
    return image(0.0), image(-3.0), image(3.0), depth, sparse, validity, K


def run_variant(a, variant):
    for m in ["torchvision", "matplotlib", "matplotlib.pyplot", "torch.utils.tensorboard"]:
        sys.modules[m] = types.ModuleType(m)
    sys.modules["matplotlib"].pyplot = sys.modules["matplotlib.pyplot"]
    sys.path.insert(0, a.structmdc_src if variant == "P+L+M+R" else a.kbnet_src)
    import torch
    if a.threads:
        torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    import posenet_model
    from net_utils import OutlierRemoval
    dev = torch.device("cpu")
    common = dict(input_channels_image=3, input_channels_depth=2, n_filters_encoder_image=[48, 96, 192, 384, 384],
                  n_filters_encoder_depth=[16, 32, 64, 128, 128], resolutions_backprojection=[0, 1, 2, 3],
                  n_filters_decoder=[256, 128, 128, 64, 12], deconv_type="up", weight_initializer="xavier_normal",
                  activation_func="leaky_relu", min_predict_depth=0.1, max_predict_depth=8.0, device=dev)
    if variant == "P+L+M+R":
        import structMDC_model
        model = structMDC_model.StructMDCModel(n_convolution_mesh_depth_refine=3, n_filter_mesh_depth_refine=8, **common)
    else:
        import kbnet_model
        model = kbnet_model.KBNetModel(min_pool_sizes_sparse_to_dense_pool=[15, 17],
                                       max_pool_sizes_sparse_to_dense_pool=[23, 27, 29],
                                       n_convolution_sparse_to_dense_pool=3, n_filter_sparse_to_dense_pool=8, **common)
    pose = posenet_model.PoseNetModel(encoder_type="resnet18", rotation_parameterization="axis",
                                      weight_initializer="xavier_normal", activation_func="relu", device=dev)
    model.train()
    pose.train()
    optimizer = torch.optim.Adam([{"params": model.parameters(), "weight_decay": 0.0},
                                  {"params": pose.parameters(), "weight_decay": 0.0}], lr=1e-4)
    outliers = OutlierRemoval(kernel_size=7, threshold=1.5)
    image0, image1, image2, depth, sparse, validity, K = batch_inputs(torch, a.batch, a.height, a.width,
                                                                       variant == "P+L+M+R")
    if a.forward:
        model.eval()
        times = []
        with torch.no_grad():
            for i in range(a.warmup + a.iters):
                t0 = time.perf_counter()
                if variant == "P+L+M+R":
                    model.forward(image=image0, mesh_depth=depth, validity_map_depth=validity, intrinsics=K)
                else:
                    model.forward(image=image0, sparse_depth=sparse, validity_map_depth=validity, intrinsics=K)
                if i >= a.warmup:
                    times.append(time.perf_counter() - t0)
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
        print(json.dumps(dict(variant=variant, forward_ms=float(np.median(times) * 1e3), peak_rss_mib=rss,
                              threads=torch.get_num_threads(), torch=torch.__version__)))
        return
    times = []
    for i in range(a.warmup + a.iters):
        t0 = time.perf_counter()
        filtered_sparse, filtered_validity = outliers.remove_outliers(sparse_depth=depth if variant == "P+L+M+R" else sparse,
                                                                       validity_map=validity)
        if variant == "P+L+M+R":
            out, _ = model.forward(image=image0, mesh_depth=depth, validity_map_depth=filtered_validity, intrinsics=K)
        else:
            out = model.forward(image=image0, sparse_depth=sparse, validity_map_depth=filtered_validity, intrinsics=K)
        pose01 = pose.forward(image0, image1)
        pose02 = pose.forward(image0, image2)
        loss, _ = model.compute_loss(image0=image0, image1=image1, image2=image2, output_depth0=out,
                                     sparse_depth0=filtered_sparse, validity_map_depth0=filtered_validity,
                                     intrinsics=K, pose01=pose01, pose02=pose02, w_color=0.15, w_structure=0.95,
                                     w_sparse_depth=2.0, w_smoothness=2.0)
        t1 = time.perf_counter()
        optimizer.zero_grad()
        loss.backward()
        t2 = time.perf_counter()
        optimizer.step()
        t3 = time.perf_counter()
        if i >= a.warmup:
            times.append([t3 - t0, t1 - t0, t2 - t1, t3 - t2])
    med = np.median(np.array(times) * 1e3, axis=0)
    n = sum(p.numel() for p in model.parameters()) + sum(p.numel() for p in pose.parameters())
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print(json.dumps(dict(variant=variant, step_ms=med[0], forward_ms=med[1], backward_ms=med[2], optimiser_ms=med[3],
                          parameters=n, peak_rss_mib=rss, threads=torch.get_num_threads(), torch=torch.__version__)))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("structmdc_src")
    ap.add_argument("kbnet_src")
    ap.add_argument("--batch", type=int, default=None, help="4 for the step, 1 with --forward")
    ap.add_argument("--height", type=int, default=448)
    ap.add_argument("--width", type=int, default=608)
    ap.add_argument("--iters", type=int, default=3)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--variants", nargs="+", default=["P", "P+L+M+R"], choices=["P", "P+L+M+R"])
    ap.add_argument("--forward", action="store_true", help="time the depth network's inference instead of a step")
    ap.add_argument("--one", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.batch is None:
        a.batch = 1 if a.forward else 4
    if a.one:
        run_variant(a, a.one)
        return
    what = "inference (eval, no_grad)" if a.forward else "training step"
    print(f"authors' {what}: {a.width}x{a.height} batch {a.batch}, {a.iters} after {a.warmup} warm-up, "
          f"threads {a.threads or 'torch default'}", file=sys.stderr)
    if a.forward:
        print("| variant | forward ms | peak RSS MiB |")
        print("|---|---|---|")
        row = lambda v, d: f"| {v} | {d['forward_ms']:.0f} | {d['peak_rss_mib']:.0f} |"
    else:
        print("| variant | step ms | forward ms | backward ms | optimiser ms | parameters | peak RSS MiB |")
        print("|---|---|---|---|---|---|---|")
        row = lambda v, d: (f"| {v} | {d['step_ms']:.0f} | {d['forward_ms']:.0f} | {d['backward_ms']:.0f} "
                            f"| {d['optimiser_ms']:.1f} | {d['parameters']} | {d['peak_rss_mib']:.0f} |")
    for v in a.variants:
        r = subprocess.run([sys.executable] + sys.argv + ["--one", v], check=True, capture_output=True, text=True)
        print(row(v, json.loads(r.stdout.strip().splitlines()[-1])), flush=True)


if __name__ == "__main__":
    main()
