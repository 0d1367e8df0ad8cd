//! Forward + backward of the full objective at the paper's VOID crop (448 x 608, batch 1 and 4,
//! two neighbour frames), on the CPU.

use criterion::{criterion_group, criterion_main, Criterion};
use structmdc_losses::{total_loss, LossConfig, LossInputs, Neighbour};
use tch::{Device, Kind, Tensor};

fn bench(c: &mut Criterion) {
    let opts = (Kind::Float, Device::Cpu);
    let (h, w) = (448, 608);
    for b in [1i64, 4] {
        tch::manual_seed(0);
        let image = Tensor::rand([b, 3, h, w], opts);
        let neighbours_img = [Tensor::rand([b, 3, h, w], opts), Tensor::rand([b, 3, h, w], opts)];
        let k = Tensor::from_slice(&[514.6f32, 0.0, 303.0, 0.0, 518.9, 223.0, 0.0, 0.0, 1.0]).view([1, 3, 3]).repeat([b, 1, 1]);
        let pose = Tensor::eye(4, opts);
        let _ = pose.narrow(0, 0, 1).narrow(1, 3, 1).fill_(0.05);
        let pose = pose.view([1, 4, 4]).repeat([b, 1, 1]);
        let sparse = Tensor::rand([b, 1, h, w], opts).gt(0.995).to_kind(Kind::Float) * 3.0;
        let depth0 = Tensor::rand([b, 1, h, w], opts) * 4.0 + 0.5;
        let neighbours: Vec<Neighbour> = neighbours_img.iter().map(|i| Neighbour { image: i, pose_target_to_source: &pose }).collect();
        let config = LossConfig::paper();
        c.bench_function(&format!("total_loss_fwd_bwd_b{b}_448x608"), |bench| {
            bench.iter(|| {
                let depth = depth0.copy().set_requires_grad(true);
                let inputs = LossInputs {
                    image: &image,
                    depth: &depth,
                    sparse_depth: &sparse,
                    validity: None,
                    intrinsics: &k,
                    neighbours: &neighbours,
                };
                let terms = total_loss(&inputs, &config).unwrap();
                terms.total.backward();
                depth.grad().sum(Kind::Float).double_value(&[])
            })
        });
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
