//! The zip format of torch >= 1.6: `<name>/data.pkl` holds the pickled object, `<name>/data/<key>` the raw
//! bytes of each storage its persistent ids name, `<name>/byteorder` (when present) their byte order.

use std::collections::HashMap;
use std::io::{Cursor, Read};

use zip::result::ZipError;
use zip::ZipArchive;

use crate::error::PthError;
use crate::pickle::{unpickle, Converter};
use crate::value::Value;
use crate::Limits;

type Archive<'a> = ZipArchive<Cursor<&'a [u8]>>;

pub(crate) fn load(bytes: &[u8], limits: &Limits) -> Result<Value, PthError> {
    let cap = limits.output_limit(bytes.len());
    let mut archive = ZipArchive::new(Cursor::new(bytes)).map_err(|e| zip_error("", &e))?;

    let mut pkl_name: Option<String> = None;
    for name in archive.file_names() {
        if name == "data.pkl" || name.ends_with("/data.pkl") {
            if let Some(first) = pkl_name {
                return Err(PthError::MultipleDataPkl { first, second: name.to_owned() });
            }
            pkl_name = Some(name.to_owned());
        }
    }
    let pkl_name = pkl_name.ok_or(PthError::MissingDataPkl)?;
    let prefix = &pkl_name[..pkl_name.len() - "data.pkl".len()];

    let byteorder_name = format!("{prefix}byteorder");
    if archive.index_for_name(&byteorder_name).is_some() {
        let order = read_entry(&mut archive, &byteorder_name, 64)?;
        let order = String::from_utf8_lossy(&order);
        if order.trim() != "little" {
            return Err(PthError::BigEndian { found: order.trim().to_owned() });
        }
    }

    let pkl = read_entry(&mut archive, &pkl_name, cap)?;
    let pickle = unpickle(&pkl, 0)?;

    // Each storage once, as many bytes as its largest reference claims.
    let mut needed: HashMap<&str, u64> = HashMap::new();
    for storage in &pickle.storages {
        let bytes = storage.numel.checked_mul(storage.dtype.size() as u64).ok_or_else(|| PthError::NumelOverflow {
            key: storage.key.clone(),
            detail: format!("storage of {} elements", storage.numel),
        })?;
        let entry = needed.entry(&storage.key).or_insert(0);
        *entry = (*entry).max(bytes);
    }
    let mut keys: Vec<(&str, u64)> = needed.into_iter().collect();
    keys.sort_unstable();
    let mut data: Vec<(String, Vec<u8>)> = Vec::with_capacity(keys.len());
    for (key, bytes) in keys {
        let name = format!("{prefix}data/{key}");
        if archive.index_for_name(&name).is_none() {
            return Err(PthError::MissingStorage { key: key.to_owned() });
        }
        let storage = read_entry(&mut archive, &name, cap)?;
        if (storage.len() as u64) < bytes {
            return Err(PthError::StorageTooShort {
                key: key.to_owned(),
                needed: bytes,
                available: storage.len() as u64,
            });
        }
        data.push((key.to_owned(), storage));
    }
    let storages: HashMap<String, &[u8]> = data.iter().map(|(k, v)| (k.clone(), v.as_slice())).collect();

    let mut budget = limits.budget(bytes.len(), pkl.len());
    Converter { pickle: &pickle, storages: &storages, budget: &mut budget }.convert(&pickle.root, 0)
}

/// Reads all of entry `name` (to its end, so that its CRC is checked), but never more than `cap` bytes (more
/// is [`PthError::TooLarge`]). Memory grows with what is really read, not with what the archive claims.
fn read_entry(archive: &mut Archive<'_>, name: &str, cap: u64) -> Result<Vec<u8>, PthError> {
    let mut entry = archive.by_name(name).map_err(|e| zip_error(name, &e))?;
    let mut out = Vec::new();
    (&mut entry)
        .take(cap.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(|e| PthError::Zip { message: format!("entry `{name}`: {e}") })?;
    if out.len() as u64 > cap {
        return Err(PthError::TooLarge { what: format!("zip entry `{name}`"), limit: cap });
    }
    Ok(out)
}

fn zip_error(name: &str, e: &ZipError) -> PthError {
    let message = if name.is_empty() { e.to_string() } else { format!("entry `{name}`: {e}") };
    PthError::Zip { message }
}
