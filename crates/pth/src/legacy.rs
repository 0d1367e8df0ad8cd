//! The legacy format of torch <= 1.5: five pickles in a row (magic number, protocol version, system info,
//! the object, the list of its storage keys), then for each key in that list an 8-byte little-endian element
//! count followed by the storage's raw bytes.

use std::collections::HashMap;

use crate::error::PthError;
use crate::pickle::{unpickle, Converter, Node, Obj};
use crate::value::Value;
use crate::Limits;

/// `0x1950a86a20f9469cfc6c` as pickle's LONG1 writes it: little-endian two's complement, 10 bytes.
const MAGIC: [u8; 10] = [0x6c, 0xfc, 0x9c, 0x46, 0xf9, 0x20, 0x6a, 0xa8, 0x50, 0x19];
const PROTOCOL_VERSION: i64 = 1001;

pub(crate) fn load(bytes: &[u8], limits: &Limits) -> Result<Value, PthError> {
    let magic = unpickle(bytes, 0)?;
    match &magic.root {
        Obj::BigInt(b, _) if **b == MAGIC => {}
        _ => return Err(PthError::BadMagic),
    }
    let mut pos = magic.len;

    let version = unpickle(bytes, pos)?;
    match version.root {
        Obj::Int(PROTOCOL_VERSION) => {}
        Obj::Int(v) => return Err(PthError::UnsupportedVersion { version: v }),
        _ => return Err(PthError::Malformed { offset: pos, reason: "the protocol version is not an int".into() }),
    }
    pos += version.len;

    let sys_info = unpickle(bytes, pos)?;
    if let Obj::Node(i) = sys_info.root {
        if let Node::Dict(items, _) = &sys_info.arena[i] {
            let little = items.iter().find(|(k, _)| matches!(k, Obj::Str(s) if &**s == "little_endian"));
            if let Some((_, Obj::Bool(false))) = little {
                return Err(PthError::BigEndian { found: "little_endian: False".into() });
            }
        }
    }
    pos += sys_info.len;

    let main = unpickle(bytes, pos)?;
    pos += main.len;

    let keys_at = pos;
    let keys_pickle = unpickle(bytes, pos)?;
    pos += keys_pickle.len;
    let not_a_list =
        || PthError::Malformed { offset: keys_at, reason: "the storage keys are not a list of strings".into() };
    let Obj::Node(i) = keys_pickle.root else {
        return Err(not_a_list());
    };
    let (Node::List(keys) | Node::Tuple(keys)) = &keys_pickle.arena[i] else {
        return Err(not_a_list());
    };

    // The element size of each storage comes from the references to it in the object.
    let mut dtypes = HashMap::new();
    for storage in &main.storages {
        dtypes.entry(storage.key.as_str()).or_insert(storage.dtype);
    }
    let mut storages: HashMap<String, &[u8]> = HashMap::new();
    for key in keys {
        let Obj::Str(key) = key else {
            return Err(not_a_list());
        };
        let Some(dtype) = dtypes.get(&**key) else {
            return Err(PthError::BadStorageRef {
                reason: format!("storage `{key}` is listed, but nothing refers to it"),
            });
        };
        let header_at = pos;
        let Some(header) = bytes.get(pos..pos + 8) else {
            return Err(PthError::Truncated { context: format!("the header of storage `{key}`"), offset: bytes.len() });
        };
        pos += 8;
        let numel = i64::from_le_bytes(header.try_into().expect("8 bytes"));
        if numel < 0 {
            return Err(PthError::NegativeSize { key: key.to_string(), value: numel });
        }
        let len = (numel as u64).checked_mul(dtype.size() as u64).ok_or_else(|| PthError::NumelOverflow {
            key: key.to_string(),
            detail: format!("storage of {numel} elements (header at byte {header_at})"),
        })?;
        let available = (bytes.len() - pos) as u64;
        if len > available {
            return Err(PthError::Truncated {
                context: format!("storage `{key}` ({len} bytes, {available} left)"),
                offset: bytes.len(),
            });
        }
        storages.insert(key.to_string(), &bytes[pos..pos + len as usize]);
        pos += len as usize;
    }

    let mut budget = limits.budget(bytes.len(), main.len);
    Converter { pickle: &main, storages: &storages, budget: &mut budget }.convert(&main.root, 0)
}
