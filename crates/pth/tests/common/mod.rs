//! Shared by the integration tests: the committed fixtures, and a small pickle writer for crafting
//! checkpoints (valid and broken) that torch would not write.
#![allow(dead_code)]

use std::io::{Cursor, Write};
use std::path::PathBuf;

/// A committed fixture: this crate's generated files, or the project's parity fixtures made with the
/// authors' code (`fixtures/official-small`, for the KBNet checkpoints).
pub fn fixture(name: &str) -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let own = root.join("tests/fixtures").join(name);
    if own.exists() {
        return own;
    }
    root.join("../../fixtures/official-small").join(name)
}

pub fn fixture_bytes(name: &str) -> Vec<u8> {
    std::fs::read(fixture(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Writes pickle opcodes (protocol 2 unless told otherwise).
#[derive(Default)]
pub struct Pickler(pub Vec<u8>);

impl Pickler {
    pub fn new() -> Pickler {
        Pickler(vec![0x80, 2])
    }

    pub fn op(&mut self, opcode: u8) -> &mut Self {
        self.0.push(opcode);
        self
    }

    pub fn raw(&mut self, bytes: &[u8]) -> &mut Self {
        self.0.extend_from_slice(bytes);
        self
    }

    pub fn mark(&mut self) -> &mut Self {
        self.op(b'(')
    }

    pub fn tuple(&mut self) -> &mut Self {
        self.op(b't')
    }

    pub fn int(&mut self, v: i64) -> &mut Self {
        match i32::try_from(v) {
            Ok(small) => self.op(b'J').raw(&small.to_le_bytes()),
            Err(_) => self.op(0x8a).raw(&[8]).raw(&v.to_le_bytes()),
        }
    }

    pub fn str(&mut self, s: &str) -> &mut Self {
        self.op(b'X').raw(&(s.len() as u32).to_le_bytes()).raw(s.as_bytes())
    }

    pub fn global(&mut self, module: &str, name: &str) -> &mut Self {
        self.op(b'c').raw(module.as_bytes()).raw(b"\n").raw(name.as_bytes()).raw(b"\n")
    }

    pub fn ints_tuple(&mut self, values: &[i64]) -> &mut Self {
        self.mark();
        for &v in values {
            self.int(v);
        }
        self.tuple()
    }

    /// `_rebuild_tensor_v2(<float storage `key` of `numel`>, offset, size, stride, False, OrderedDict())`;
    /// `legacy` adds the sixth persistent-id item (no view).
    pub fn tensor(
        &mut self,
        key: &str,
        numel: i64,
        legacy: bool,
        offset: i64,
        size: &[i64],
        stride: &[i64],
    ) -> &mut Self {
        self.global("torch._utils", "_rebuild_tensor_v2").mark();
        self.mark().str("storage").global("torch", "FloatStorage").str(key).str("cpu").int(numel);
        if legacy {
            self.op(b'N');
        }
        self.tuple().op(b'Q');
        self.int(offset).ints_tuple(size).ints_tuple(stride).op(0x89);
        self.global("collections", "OrderedDict").op(b')').op(b'R');
        self.tuple().op(b'R')
    }

    pub fn stop(&mut self) -> Vec<u8> {
        self.op(b'.');
        std::mem::take(&mut self.0)
    }
}

/// The pickle of `{"t": <that tensor>}`.
pub fn tensor_dict(numel: i64, legacy: bool, offset: i64, size: &[i64], stride: &[i64]) -> Vec<u8> {
    let mut p = Pickler::new();
    p.op(b'}').str("t").tensor("0", numel, legacy, offset, size, stride).op(b's');
    p.stop()
}

/// A zip archive of these entries, stored uncompressed (or deflated).
pub fn zip_file(entries: &[(&str, &[u8])], deflate: bool) -> Vec<u8> {
    let mut writer = zip::ZipWriter::new(Cursor::new(Vec::new()));
    let method = if deflate { zip::CompressionMethod::Deflated } else { zip::CompressionMethod::Stored };
    let options = zip::write::SimpleFileOptions::default().compression_method(method);
    for (name, data) in entries {
        writer.start_file(*name, options).unwrap();
        writer.write_all(data).unwrap();
    }
    writer.finish().unwrap().into_inner()
}

/// A zip checkpoint named `archive` with this `data.pkl` and storages.
pub fn zip_checkpoint(pkl: &[u8], storages: &[(&str, &[u8])]) -> Vec<u8> {
    let names: Vec<String> = storages.iter().map(|(k, _)| format!("archive/data/{k}")).collect();
    let mut entries: Vec<(&str, &[u8])> = vec![("archive/data.pkl", pkl), ("archive/byteorder", b"little")];
    entries.extend(names.iter().map(String::as_str).zip(storages.iter().map(|(_, d)| *d)));
    entries.push(("archive/version", b"3\n"));
    zip_file(&entries, false)
}

/// A legacy checkpoint: magic, protocol version, system info, `main`, the key list, then each storage as
/// (element count in its header, raw bytes).
pub fn legacy_checkpoint(main: &[u8], storages: &[(&str, i64, &[u8])]) -> Vec<u8> {
    let mut out = Vec::new();
    let magic: [u8; 10] = [0x6c, 0xfc, 0x9c, 0x46, 0xf9, 0x20, 0x6a, 0xa8, 0x50, 0x19];
    out.extend(Pickler::new().op(0x8a).raw(&[10]).raw(&magic).stop());
    out.extend(Pickler::new().int(1001).stop());
    out.extend(Pickler::new().op(b'}').str("little_endian").op(0x88).op(b's').stop());
    out.extend_from_slice(main);
    let mut keys = Pickler::new();
    keys.op(b']').mark();
    for (key, _, _) in storages {
        keys.str(key);
    }
    out.extend(keys.op(b'e').stop());
    for (_, numel, data) in storages {
        out.extend_from_slice(&numel.to_le_bytes());
        out.extend_from_slice(data);
    }
    out
}

/// `n` float32 values 0, 1, 2, ... as little-endian bytes.
pub fn f32_bytes(n: usize) -> Vec<u8> {
    (0..n).flat_map(|i| (i as f32).to_le_bytes()).collect()
}
