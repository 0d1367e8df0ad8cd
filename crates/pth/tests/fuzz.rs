//! Random bytes and random damage to real checkpoints: `load_bytes` returns, and what it returns is
//! consistent; it never panics, overflows the stack, or hangs.

mod common;

use std::io::Read;

use proptest::prelude::*;
use structmdc_pth::{load_bytes, tensors};

const FIXTURES: [&str; 6] = [
    "kbnet_depth_model.pth",
    "kbnet_depth_model-legacy.pth",
    "dtypes-legacy.pth",
    "views-protocol4-legacy.pth",
    "misc-legacy.pth",
    "misc.pth",
];

fn fixtures() -> &'static [Vec<u8>] {
    static CELL: std::sync::OnceLock<Vec<Vec<u8>>> = std::sync::OnceLock::new();
    CELL.get_or_init(|| FIXTURES.iter().map(|n| common::fixture_bytes(n)).collect())
}

/// The entries of a zip fixture, so that its data.pkl can be damaged and the archive rebuilt with valid CRCs.
fn zip_entries(name: &str) -> Vec<(String, Vec<u8>)> {
    let bytes = common::fixture_bytes(name);
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(&bytes[..])).unwrap();
    (0..archive.len())
        .map(|i| {
            let mut f = archive.by_index(i).unwrap();
            let mut data = Vec::new();
            f.read_to_end(&mut data).unwrap();
            (f.name().to_owned(), data)
        })
        .collect()
}

/// Loads, and if that succeeds, checks what came back.
fn exercise(bytes: &[u8]) {
    if let Ok(value) = load_bytes(bytes) {
        for (_, t) in tensors(&value) {
            assert_eq!(t.data().len(), t.numel() * t.dtype().size());
            assert_eq!(t.numel(), t.shape().iter().product::<usize>());
            assert_eq!(t.to_f32_vec().len(), t.numel());
        }
    }
}

fn damage(mut bytes: Vec<u8>, flips: &[(usize, u8)], cut: Option<usize>) -> Vec<u8> {
    for &(at, xor) in flips {
        if !bytes.is_empty() {
            let i = at % bytes.len();
            bytes[i] ^= xor.max(1);
        }
    }
    if let Some(cut) = cut {
        let keep = cut % (bytes.len() + 1);
        bytes.truncate(keep);
    }
    bytes
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 512, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(
        prefix in prop_oneof![Just(&b""[..]), Just(&b"PK\x03\x04"[..]), Just(&b"\x80\x02"[..]), Just(&b"\x80\x04\x95"[..])],
        body in proptest::collection::vec(any::<u8>(), 0..2048),
    ) {
        exercise(&[prefix, &body].concat());
    }

    #[test]
    fn damaged_fixtures_never_panic(
        which in 0..FIXTURES.len(),
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..8),
        cut in proptest::option::of(any::<usize>()),
    ) {
        exercise(&damage(fixtures()[which].clone(), &flips, cut));
    }

    #[test]
    fn damaged_pickles_inside_valid_zips_never_panic(
        which in 0..2usize,
        flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8),
        cut in proptest::option::of(any::<usize>()),
    ) {
        let name = ["views.pth", "misc.pth"][which];
        let mut entries = zip_entries(name);
        for (entry, data) in &mut entries {
            if entry.ends_with("/data.pkl") {
                *data = damage(std::mem::take(data), &flips, cut);
            }
        }
        let refs: Vec<(&str, &[u8])> = entries.iter().map(|(n, d)| (n.as_str(), d.as_slice())).collect();
        exercise(&common::zip_file(&refs, false));
    }
}
