//! A restricted unpickler: it reads the pickle opcodes torch writes (protocols 2 to 5) into a flat arena of
//! objects, resolves only the allow-listed globals, interprets their calls itself, and never executes anything.
//!
//! Containers live in an arena and refer to each other by index, so a pickle that nests deeply, shares
//! containers or makes them refer to themselves cannot overflow the stack while being read or dropped;
//! [`Converter`] turns the arena into a [`Value`] tree under a depth limit and a size budget.

use std::collections::HashMap;
use std::rc::Rc;

use crate::error::PthError;
use crate::value::{DType, Tensor, Value};

/// A global the unpickler may refer to. Nothing else can be named.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Global {
    OrderedDict,
    RebuildTensorV2,
    RebuildParameter,
    Storage(DType),
    /// `_codecs.encode`: how protocol 2 pickles `bytes` (`encode(text, 'latin1')`); only that is accepted.
    CodecsEncode,
}

impl Global {
    fn resolve(module: &str, name: &str, offset: usize) -> Result<Global, PthError> {
        let global = match (module, name) {
            ("collections", "OrderedDict") => Some(Global::OrderedDict),
            ("torch._utils", "_rebuild_tensor_v2") => Some(Global::RebuildTensorV2),
            ("torch._utils", "_rebuild_parameter") => Some(Global::RebuildParameter),
            ("torch", class) => DType::from_storage_class(class).map(Global::Storage),
            ("_codecs", "encode") => Some(Global::CodecsEncode),
            _ => None,
        };
        global.ok_or_else(|| PthError::DisallowedGlobal { module: module.into(), name: name.into(), offset })
    }

    fn describe(self) -> String {
        match self {
            Global::OrderedDict => "collections.OrderedDict".into(),
            Global::RebuildTensorV2 => "torch._utils._rebuild_tensor_v2".into(),
            Global::RebuildParameter => "torch._utils._rebuild_parameter".into(),
            Global::Storage(dtype) => format!("the torch storage class of {dtype}"),
            Global::CodecsEncode => "_codecs.encode".into(),
        }
    }
}

/// What a persistent id names: a storage (in the zip format: the entry `data/<key>`; in the legacy format:
/// the record `key` after the pickles), maybe a view of part of it (legacy only).
#[derive(Debug)]
pub(crate) struct StorageRef {
    pub dtype: DType,
    pub key: String,
    /// Elements of `dtype` the storage has, as the reference claims.
    pub numel: u64,
    /// `(view key, offset, length)` in elements: the tensor's storage is this slice of the root storage.
    pub view: Option<(String, u64, u64)>,
}

impl StorageRef {
    /// Reads torch's persistent id tuple `('storage', class, key, location, numel[, view_metadata])`.
    fn parse(items: &[Obj], arena: &[Node]) -> Result<StorageRef, PthError> {
        let bad = |reason: &str| PthError::BadStorageRef { reason: reason.into() };
        if !(5..=6).contains(&items.len()) {
            return Err(bad(&format!("a tuple of {} items (expected 5 or 6)", items.len())));
        }
        match &items[0] {
            Obj::Str(s) if &**s == "storage" => {}
            _ => return Err(bad("the first item is not the string 'storage'")),
        }
        let dtype = match items[1] {
            Obj::Global(Global::Storage(dtype)) => dtype,
            _ => return Err(bad("the second item is not a torch storage class")),
        };
        let key = match &items[2] {
            Obj::Str(s) => s.to_string(),
            _ => return Err(bad("the storage key is not a string")),
        };
        let numel = match items[4] {
            Obj::Int(n) if n >= 0 => n as u64,
            Obj::Int(n) => return Err(PthError::NegativeSize { key, value: n }),
            _ => return Err(bad("the element count is not an int")),
        };
        let view = match items.get(5) {
            None | Some(Obj::None) => None,
            Some(Obj::Node(i)) => match &arena[*i] {
                Node::Tuple(v) if v.len() == 3 => match (&v[0], &v[1], &v[2]) {
                    (Obj::Str(view_key), Obj::Int(offset), Obj::Int(size)) => {
                        if *offset < 0 {
                            return Err(PthError::NegativeOffset { key, value: *offset });
                        }
                        if *size < 0 {
                            return Err(PthError::NegativeSize { key, value: *size });
                        }
                        Some((view_key.to_string(), *offset as u64, *size as u64))
                    }
                    _ => return Err(bad("the view metadata is not (str, int, int)")),
                },
                _ => return Err(bad("the view metadata is not a 3-tuple")),
            },
            Some(_) => return Err(bad("the view metadata is neither None nor a tuple")),
        };
        Ok(StorageRef { dtype, key, numel, view })
    }
}

/// The arguments of `torch._utils._rebuild_tensor_v2`, kept unchecked until the storage is at hand.
#[derive(Debug)]
pub(crate) struct TensorSpec {
    storage: Rc<StorageRef>,
    offset: i64,
    size: Rc<[i64]>,
    stride: Rc<[i64]>,
    requires_grad: bool,
    /// Where the call that made it is in the pickle, for messages.
    at: usize,
}

/// An object on the unpickler's stack or in its memo. Cheap to clone: containers are arena indices.
#[derive(Debug, Clone)]
pub(crate) enum Obj {
    None,
    Bool(bool),
    Int(i64),
    /// An integer wider than 64 bits: its little-endian two's-complement bytes, and where it was read.
    BigInt(Rc<[u8]>, usize),
    Float(f64),
    Str(Rc<str>),
    Bytes(Rc<[u8]>),
    Global(Global),
    Node(usize),
    Storage(Rc<StorageRef>),
    Tensor(Rc<TensorSpec>),
}

impl Obj {
    fn type_name(&self, arena: &[Node]) -> &'static str {
        match self {
            Obj::None => "None",
            Obj::Bool(_) => "bool",
            Obj::Int(_) | Obj::BigInt(..) => "int",
            Obj::Float(_) => "float",
            Obj::Str(_) => "str",
            Obj::Bytes(_) => "bytes",
            Obj::Global(_) => "global",
            Obj::Node(i) => match arena[*i] {
                Node::List(_) => "list",
                Node::Tuple(_) => "tuple",
                Node::Dict(..) => "dict",
            },
            Obj::Storage(_) => "storage",
            Obj::Tensor(_) => "tensor",
        }
    }
}

/// A dict key that can be compared cheaply, so that re-setting a key replaces its value in place (as in Python)
/// without a quadratic scan. Keys of other types are never deduplicated.
#[derive(Debug, PartialEq, Eq, Hash)]
pub(crate) enum DictKey {
    None,
    Int(i64),
    Str(Rc<str>),
}

impl DictKey {
    fn of(obj: &Obj) -> Option<DictKey> {
        match obj {
            Obj::None => Some(DictKey::None),
            Obj::Int(i) => Some(DictKey::Int(*i)),
            Obj::Bool(b) => Some(DictKey::Int(i64::from(*b))),
            Obj::Str(s) => Some(DictKey::Str(s.clone())),
            _ => None,
        }
    }
}

#[derive(Debug)]
pub(crate) enum Node {
    List(Vec<Obj>),
    Tuple(Vec<Obj>),
    Dict(Vec<(Obj, Obj)>, HashMap<DictKey, usize>),
}

/// One pickle, read: its root object, the arena its containers live in, and every storage it refers to.
#[derive(Debug)]
pub(crate) struct Pickle {
    pub root: Obj,
    pub arena: Vec<Node>,
    pub storages: Vec<Rc<StorageRef>>,
    /// Bytes of input the pickle took, from its first opcode to its STOP.
    pub len: usize,
}

mod op {
    pub const MARK: u8 = b'(';
    pub const STOP: u8 = b'.';
    pub const POP: u8 = b'0';
    pub const POP_MARK: u8 = b'1';
    pub const DUP: u8 = b'2';
    pub const INT: u8 = b'I';
    pub const BININT: u8 = b'J';
    pub const BININT1: u8 = b'K';
    pub const LONG: u8 = b'L';
    pub const BININT2: u8 = b'M';
    pub const NONE: u8 = b'N';
    pub const BINPERSID: u8 = b'Q';
    pub const REDUCE: u8 = b'R';
    pub const BINSTRING: u8 = b'T';
    pub const SHORT_BINSTRING: u8 = b'U';
    pub const BINUNICODE: u8 = b'X';
    pub const APPEND: u8 = b'a';
    pub const BUILD: u8 = b'b';
    pub const GLOBAL: u8 = b'c';
    pub const DICT: u8 = b'd';
    pub const EMPTY_DICT: u8 = b'}';
    pub const APPENDS: u8 = b'e';
    pub const GET: u8 = b'g';
    pub const BINGET: u8 = b'h';
    pub const INST: u8 = b'i';
    pub const LONG_BINGET: u8 = b'j';
    pub const LIST: u8 = b'l';
    pub const EMPTY_LIST: u8 = b']';
    pub const OBJ: u8 = b'o';
    pub const PUT: u8 = b'p';
    pub const BINPUT: u8 = b'q';
    pub const LONG_BINPUT: u8 = b'r';
    pub const SETITEM: u8 = b's';
    pub const TUPLE: u8 = b't';
    pub const EMPTY_TUPLE: u8 = b')';
    pub const SETITEMS: u8 = b'u';
    pub const BINFLOAT: u8 = b'G';
    pub const PROTO: u8 = 0x80;
    pub const NEWOBJ: u8 = 0x81;
    pub const TUPLE1: u8 = 0x85;
    pub const TUPLE2: u8 = 0x86;
    pub const TUPLE3: u8 = 0x87;
    pub const NEWTRUE: u8 = 0x88;
    pub const NEWFALSE: u8 = 0x89;
    pub const LONG1: u8 = 0x8a;
    pub const LONG4: u8 = 0x8b;
    pub const BINBYTES: u8 = b'B';
    pub const SHORT_BINBYTES: u8 = b'C';
    pub const SHORT_BINUNICODE: u8 = 0x8c;
    pub const BINUNICODE8: u8 = 0x8d;
    pub const BINBYTES8: u8 = 0x8e;
    pub const NEWOBJ_EX: u8 = 0x92;
    pub const STACK_GLOBAL: u8 = 0x93;
    pub const MEMOIZE: u8 = 0x94;
    pub const FRAME: u8 = 0x95;
    pub const BYTEARRAY8: u8 = 0x96;
}

/// Reads one pickle from `data[start..]`, up to and including its STOP opcode. Offsets in errors are
/// positions in `data`.
pub(crate) fn unpickle(data: &[u8], start: usize) -> Result<Pickle, PthError> {
    let mut m = Machine {
        data,
        pos: start,
        op_at: start,
        opcode: 0,
        stack: Vec::new(),
        marks: Vec::new(),
        memo: HashMap::new(),
        arena: Vec::new(),
        storages: Vec::new(),
        copies_left: 0,
        copies_limit: 0,
    };
    // An honest pickle copies a few items per tensor (its call arguments, size and stride), each written with
    // one or more bytes.
    m.copies_limit = 8 * (data.len().saturating_sub(start) as u64) + 4096;
    m.copies_left = m.copies_limit;
    let root = m.run()?;
    Ok(Pickle { root, arena: m.arena, storages: m.storages, len: m.pos - start })
}

struct Machine<'a> {
    data: &'a [u8],
    pos: usize,
    /// Where the opcode being executed starts, for messages.
    op_at: usize,
    opcode: u8,
    stack: Vec<Obj>,
    /// Stack lengths at each MARK still open.
    marks: Vec<usize>,
    memo: HashMap<u64, Obj>,
    arena: Vec<Node>,
    storages: Vec<Rc<StorageRef>>,
    /// Items [`Machine::tuple_items`] may still copy, and how many it could at the start.
    copies_left: u64,
    copies_limit: u64,
}

impl<'a> Machine<'a> {
    fn take(&mut self, n: u64, what: &str) -> Result<&'a [u8], PthError> {
        let available = (self.data.len() - self.pos) as u64;
        if n > available {
            return Err(PthError::Truncated {
                context: format!("{what} at byte {}", self.op_at),
                offset: self.data.len(),
            });
        }
        let slice = &self.data[self.pos..self.pos + n as usize];
        self.pos += n as usize;
        Ok(slice)
    }

    fn take_array<const N: usize>(&mut self) -> Result<[u8; N], PthError> {
        let mut b = [0u8; N];
        b.copy_from_slice(self.take(N as u64, "an opcode's argument")?);
        Ok(b)
    }

    /// A newline-terminated argument (text opcodes), without the newline.
    fn take_line(&mut self) -> Result<&'a str, PthError> {
        let rest = &self.data[self.pos..];
        let Some(n) = rest.iter().position(|&b| b == b'\n') else {
            return Err(PthError::Truncated { context: "a text argument".into(), offset: self.data.len() });
        };
        self.pos += n + 1;
        std::str::from_utf8(&rest[..n]).map_err(|_| PthError::InvalidUtf8 { offset: self.op_at })
    }

    fn malformed(&self, reason: impl Into<String>) -> PthError {
        PthError::Malformed { offset: self.op_at, reason: reason.into() }
    }

    fn push(&mut self, obj: Obj) {
        self.stack.push(obj);
    }

    fn new_node(&mut self, node: Node) -> Obj {
        self.arena.push(node);
        Obj::Node(self.arena.len() - 1)
    }

    /// Pops one object, never below the innermost open MARK.
    fn pop(&mut self) -> Result<Obj, PthError> {
        let floor = self.marks.last().copied().unwrap_or(0);
        if self.stack.len() <= floor {
            return Err(PthError::StackUnderflow { opcode: self.opcode, offset: self.op_at });
        }
        Ok(self.stack.pop().expect("checked above"))
    }

    fn top(&self) -> Result<&Obj, PthError> {
        let floor = self.marks.last().copied().unwrap_or(0);
        if self.stack.len() <= floor {
            return Err(PthError::StackUnderflow { opcode: self.opcode, offset: self.op_at });
        }
        Ok(self.stack.last().expect("checked above"))
    }

    /// Everything above the innermost MARK, which is closed.
    fn pop_mark(&mut self) -> Result<Vec<Obj>, PthError> {
        let mark = self.marks.pop().ok_or(PthError::MissingMark { opcode: self.opcode, offset: self.op_at })?;
        Ok(self.stack.split_off(mark))
    }

    fn str_obj(&self, bytes: &[u8]) -> Result<Obj, PthError> {
        let s = std::str::from_utf8(bytes).map_err(|_| PthError::InvalidUtf8 { offset: self.op_at })?;
        Ok(Obj::Str(Rc::from(s)))
    }

    fn int_from_le(&self, bytes: &[u8]) -> Obj {
        // Python writes the shortest two's-complement form; accept any width that fits i64 after sign extension.
        let negative = bytes.last().is_some_and(|b| b & 0x80 != 0);
        let fill = if negative { 0xff } else { 0x00 };
        if bytes.len() > 8 && !(bytes[8..].iter().all(|&b| b == fill) && (bytes[7] & 0x80 != 0) == negative) {
            return Obj::BigInt(Rc::from(bytes), self.op_at);
        }
        let mut b = [fill; 8];
        let n = bytes.len().min(8);
        b[..n].copy_from_slice(&bytes[..n]);
        Obj::Int(i64::from_le_bytes(b))
    }

    fn memo_get(&self, index: u64) -> Result<Obj, PthError> {
        self.memo.get(&index).cloned().ok_or(PthError::MissingMemo { index, offset: self.op_at })
    }

    fn memo_put(&mut self, index: u64) -> Result<(), PthError> {
        let obj = self.top()?.clone();
        self.memo.insert(index, obj);
        Ok(())
    }

    fn spend_copies(&mut self, n: u64) -> Result<(), PthError> {
        if n > self.copies_left {
            return Err(PthError::TooLarge {
                what: format!("the items copied for calls (at byte {})", self.op_at),
                limit: self.copies_limit,
            });
        }
        self.copies_left -= n;
        Ok(())
    }

    /// A copy of the items of a tuple (or list). Copies are budgeted: a pickle could otherwise pass one huge
    /// memoised tuple to call after call and grow quadratically.
    fn tuple_items(&mut self, obj: &Obj, what: &str) -> Result<Vec<Obj>, PthError> {
        match obj {
            Obj::Node(i) => match &self.arena[*i] {
                Node::Tuple(items) | Node::List(items) => {
                    let items = items.clone();
                    self.spend_copies(items.len() as u64)?;
                    Ok(items)
                }
                _ => Err(self.malformed(format!("{what} is a dict, not a tuple"))),
            },
            other => Err(self.malformed(format!("{what} is a {}, not a tuple", other.type_name(&self.arena)))),
        }
    }

    fn set_items(&mut self, dict: &Obj, pairs: Vec<Obj>) -> Result<(), PthError> {
        if !pairs.len().is_multiple_of(2) {
            return Err(self.malformed("an odd number of items to set in a dict"));
        }
        let Obj::Node(i) = *dict else {
            return Err(self.malformed(format!("setting items on a {}", dict.type_name(&self.arena))));
        };
        let Node::Dict(items, index) = &mut self.arena[i] else {
            let found = dict.type_name(&self.arena);
            return Err(self.malformed(format!("setting items on a {found}")));
        };
        let mut it = pairs.into_iter();
        while let (Some(k), Some(v)) = (it.next(), it.next()) {
            match DictKey::of(&k) {
                Some(dk) => match index.get(&dk) {
                    Some(&at) => items[at].1 = v,
                    None => {
                        index.insert(dk, items.len());
                        items.push((k, v));
                    }
                },
                None => items.push((k, v)),
            }
        }
        Ok(())
    }

    fn append_items(&mut self, list: &Obj, values: Vec<Obj>) -> Result<(), PthError> {
        if let Obj::Node(i) = *list {
            if let Node::List(items) = &mut self.arena[i] {
                items.extend(values);
                return Ok(());
            }
        }
        Err(self.malformed(format!("appending to a {}", list.type_name(&self.arena))))
    }

    fn global(&self, module: &str, name: &str) -> Result<Obj, PthError> {
        Global::resolve(module, name, self.op_at).map(Obj::Global)
    }

    /// `callable(*args)` for an allowed global, interpreted here.
    fn call(&mut self, callable: Obj, args: Vec<Obj>) -> Result<Obj, PthError> {
        let Obj::Global(global) = callable else {
            return Err(self.malformed(format!("calling a {}", callable.type_name(&self.arena))));
        };
        match global {
            Global::OrderedDict => {
                let dict = self.new_node(Node::Dict(Vec::new(), HashMap::new()));
                match args.as_slice() {
                    [] => {}
                    [items] => {
                        let mut pairs = Vec::new();
                        for pair in self.tuple_items(items, "an OrderedDict's argument")? {
                            let kv = self.tuple_items(&pair, "an OrderedDict item")?;
                            if kv.len() != 2 {
                                return Err(self.malformed("an OrderedDict item that is not a pair"));
                            }
                            pairs.extend(kv);
                        }
                        self.set_items(&dict, pairs)?;
                    }
                    _ => return Err(self.malformed("OrderedDict called with more than one argument")),
                }
                Ok(dict)
            }
            Global::RebuildTensorV2 => {
                if !(6..=7).contains(&args.len()) {
                    return Err(self.malformed(format!("_rebuild_tensor_v2 with {} arguments", args.len())));
                }
                let Obj::Storage(storage) = &args[0] else {
                    let found = args[0].type_name(&self.arena);
                    return Err(self.malformed(format!("_rebuild_tensor_v2 on a {found}, not a storage")));
                };
                let Obj::Int(offset) = args[1] else {
                    return Err(self.malformed("_rebuild_tensor_v2: the storage offset is not an int"));
                };
                let ints = |m: &mut Self, obj: &Obj, what: &str| -> Result<Vec<i64>, PthError> {
                    m.tuple_items(obj, what)?
                        .iter()
                        .map(|o| match o {
                            Obj::Int(v) => Ok(*v),
                            _ => Err(m.malformed(format!("_rebuild_tensor_v2: {what} holds a non-int"))),
                        })
                        .collect()
                };
                let size: Rc<[i64]> = ints(self, &args[2], "the size")?.into();
                let stride: Rc<[i64]> = ints(self, &args[3], "the stride")?.into();
                let requires_grad = match args[4] {
                    Obj::Bool(b) => b,
                    Obj::Int(i) => i != 0,
                    _ => return Err(self.malformed("_rebuild_tensor_v2: requires_grad is not a bool")),
                };
                // args[5] (backward hooks) and args[6] (metadata) carry nothing a reader needs.
                let at = self.op_at;
                Ok(Obj::Tensor(Rc::new(TensorSpec {
                    storage: storage.clone(),
                    offset,
                    size,
                    stride,
                    requires_grad,
                    at,
                })))
            }
            Global::RebuildParameter => {
                if args.len() != 3 {
                    return Err(self.malformed(format!("_rebuild_parameter with {} arguments", args.len())));
                }
                match (&args[0], &args[1]) {
                    (Obj::Tensor(spec), Obj::Bool(requires_grad)) => Ok(Obj::Tensor(Rc::new(TensorSpec {
                        storage: spec.storage.clone(),
                        offset: spec.offset,
                        size: Rc::clone(&spec.size),
                        stride: Rc::clone(&spec.stride),
                        requires_grad: *requires_grad,
                        at: spec.at,
                    }))),
                    _ => Err(self.malformed("_rebuild_parameter: not (tensor, bool, hooks)")),
                }
            }
            Global::CodecsEncode => match args.as_slice() {
                [Obj::Str(text), Obj::Str(codec)] if matches!(&**codec, "latin1" | "latin-1") => {
                    // The text may be one memoised string encoded again and again: budget the copy.
                    self.spend_copies(text.len() as u64)?;
                    let bytes: Option<Vec<u8>> = text.chars().map(|c| u8::try_from(u32::from(c)).ok()).collect();
                    let bytes = bytes.ok_or_else(|| self.malformed("_codecs.encode of a character beyond latin-1"))?;
                    Ok(Obj::Bytes(Rc::from(bytes)))
                }
                _ => Err(self.malformed("_codecs.encode other than (str, 'latin1')")),
            },
            Global::Storage(_) => Err(self.malformed("calling a storage class")),
        }
    }

    fn run(&mut self) -> Result<Obj, PthError> {
        loop {
            self.op_at = self.pos;
            let Some(&opcode) = self.data.get(self.pos) else {
                return Err(PthError::Truncated { context: "a pickle (no STOP opcode)".into(), offset: self.pos });
            };
            self.opcode = opcode;
            self.pos += 1;
            match opcode {
                op::PROTO => {
                    let [version] = self.take_array()?;
                    if version > 5 {
                        return Err(self.malformed(format!("pickle protocol {version} (at most 5 is read)")));
                    }
                }
                op::FRAME => {
                    // Frames only group opcodes for buffered reading; the length is not needed.
                    self.take_array::<8>()?;
                }
                op::STOP => return self.pop(),
                op::MARK => self.marks.push(self.stack.len()),
                op::POP => {
                    if self.stack.len() == self.marks.last().copied().unwrap_or(0) && !self.marks.is_empty() {
                        self.pop_mark()?;
                    } else {
                        self.pop()?;
                    }
                }
                op::POP_MARK => {
                    self.pop_mark()?;
                }
                op::DUP => {
                    let top = self.top()?.clone();
                    self.push(top);
                }
                op::NONE => self.push(Obj::None),
                op::NEWTRUE => self.push(Obj::Bool(true)),
                op::NEWFALSE => self.push(Obj::Bool(false)),
                op::BININT => {
                    let v = i32::from_le_bytes(self.take_array()?);
                    self.push(Obj::Int(i64::from(v)));
                }
                op::BININT1 => {
                    let [v] = self.take_array()?;
                    self.push(Obj::Int(i64::from(v)));
                }
                op::BININT2 => {
                    let v = u16::from_le_bytes(self.take_array()?);
                    self.push(Obj::Int(i64::from(v)));
                }
                op::LONG1 => {
                    let [n] = self.take_array()?;
                    let bytes = self.take(u64::from(n), "a LONG1 integer")?;
                    let obj = self.int_from_le(bytes);
                    self.push(obj);
                }
                op::LONG4 => {
                    let n = i32::from_le_bytes(self.take_array()?);
                    if n < 0 {
                        return Err(self.malformed("LONG4 with a negative length"));
                    }
                    let bytes = self.take(n as u64, "a LONG4 integer")?;
                    let obj = self.int_from_le(bytes);
                    self.push(obj);
                }
                op::INT | op::LONG => {
                    let line = self.take_line()?;
                    let digits = line.strip_suffix('L').unwrap_or(line);
                    let obj = match (opcode, digits) {
                        (op::INT, "00") => Obj::Bool(false),
                        (op::INT, "01") => Obj::Bool(true),
                        _ => Obj::Int(digits.parse().map_err(|_| self.malformed(format!("bad integer {line:?}")))?),
                    };
                    self.push(obj);
                }
                op::BINFLOAT => {
                    let v = f64::from_be_bytes(self.take_array()?);
                    self.push(Obj::Float(v));
                }
                op::BINUNICODE | op::BINSTRING | op::BINBYTES => {
                    let n = u32::from_le_bytes(self.take_array()?);
                    let bytes = self.take(u64::from(n), "a string")?;
                    let obj = self.text_or_bytes(opcode, bytes)?;
                    self.push(obj);
                }
                op::SHORT_BINUNICODE | op::SHORT_BINSTRING | op::SHORT_BINBYTES => {
                    let [n] = self.take_array()?;
                    let bytes = self.take(u64::from(n), "a string")?;
                    let obj = self.text_or_bytes(opcode, bytes)?;
                    self.push(obj);
                }
                op::BINUNICODE8 | op::BINBYTES8 | op::BYTEARRAY8 => {
                    let n = u64::from_le_bytes(self.take_array()?);
                    let bytes = self.take(n, "a string")?;
                    let obj = self.text_or_bytes(opcode, bytes)?;
                    self.push(obj);
                }
                op::EMPTY_DICT => {
                    let obj = self.new_node(Node::Dict(Vec::new(), HashMap::new()));
                    self.push(obj);
                }
                op::EMPTY_LIST => {
                    let obj = self.new_node(Node::List(Vec::new()));
                    self.push(obj);
                }
                op::EMPTY_TUPLE => {
                    let obj = self.new_node(Node::Tuple(Vec::new()));
                    self.push(obj);
                }
                op::TUPLE1 | op::TUPLE2 | op::TUPLE3 => {
                    let n = usize::from(opcode - op::TUPLE1 + 1);
                    let mut items = Vec::with_capacity(n);
                    for _ in 0..n {
                        items.push(self.pop()?);
                    }
                    items.reverse();
                    let obj = self.new_node(Node::Tuple(items));
                    self.push(obj);
                }
                op::TUPLE => {
                    let items = self.pop_mark()?;
                    let obj = self.new_node(Node::Tuple(items));
                    self.push(obj);
                }
                op::LIST => {
                    let items = self.pop_mark()?;
                    let obj = self.new_node(Node::List(items));
                    self.push(obj);
                }
                op::DICT => {
                    let items = self.pop_mark()?;
                    let obj = self.new_node(Node::Dict(Vec::new(), HashMap::new()));
                    self.set_items(&obj, items)?;
                    self.push(obj);
                }
                op::APPEND => {
                    let value = self.pop()?;
                    let list = self.top()?.clone();
                    self.append_items(&list, vec![value])?;
                }
                op::APPENDS => {
                    let values = self.pop_mark()?;
                    let list = self.top()?.clone();
                    self.append_items(&list, values)?;
                }
                op::SETITEM => {
                    let value = self.pop()?;
                    let key = self.pop()?;
                    let dict = self.top()?.clone();
                    self.set_items(&dict, vec![key, value])?;
                }
                op::SETITEMS => {
                    let pairs = self.pop_mark()?;
                    let dict = self.top()?.clone();
                    self.set_items(&dict, pairs)?;
                }
                op::BINPUT => {
                    let [i] = self.take_array()?;
                    self.memo_put(u64::from(i))?;
                }
                op::LONG_BINPUT => {
                    let i = u32::from_le_bytes(self.take_array()?);
                    self.memo_put(u64::from(i))?;
                }
                op::PUT => {
                    let line = self.take_line()?;
                    let i = line.parse().map_err(|_| self.malformed(format!("bad memo index {line:?}")))?;
                    self.memo_put(i)?;
                }
                op::MEMOIZE => {
                    let i = self.memo.len() as u64;
                    self.memo_put(i)?;
                }
                op::BINGET => {
                    let [i] = self.take_array()?;
                    let obj = self.memo_get(u64::from(i))?;
                    self.push(obj);
                }
                op::LONG_BINGET => {
                    let i = u32::from_le_bytes(self.take_array()?);
                    let obj = self.memo_get(u64::from(i))?;
                    self.push(obj);
                }
                op::GET => {
                    let line = self.take_line()?;
                    let i = line.parse().map_err(|_| self.malformed(format!("bad memo index {line:?}")))?;
                    let obj = self.memo_get(i)?;
                    self.push(obj);
                }
                op::GLOBAL => {
                    let module = self.take_line()?;
                    let name = self.take_line()?;
                    let obj = self.global(module, name)?;
                    self.push(obj);
                }
                op::STACK_GLOBAL => {
                    let name = self.pop()?;
                    let module = self.pop()?;
                    let (Obj::Str(module), Obj::Str(name)) = (module, name) else {
                        return Err(self.malformed("STACK_GLOBAL needs two strings"));
                    };
                    let obj = self.global(&module, &name)?;
                    self.push(obj);
                }
                op::REDUCE => {
                    let args = self.pop()?;
                    let callable = self.pop()?;
                    let args = self.tuple_items(&args, "REDUCE's argument")?;
                    let obj = self.call(callable, args)?;
                    self.push(obj);
                }
                op::NEWOBJ => {
                    let args = self.pop()?;
                    let class = self.pop()?;
                    let args = self.tuple_items(&args, "NEWOBJ's argument")?;
                    let obj = self.call(class, args)?;
                    self.push(obj);
                }
                op::NEWOBJ_EX => {
                    let kwargs = self.pop()?;
                    let args = self.pop()?;
                    let class = self.pop()?;
                    match kwargs {
                        Obj::Node(i) if matches!(&self.arena[i], Node::Dict(items, _) if items.is_empty()) => {}
                        _ => return Err(self.malformed("NEWOBJ_EX with keyword arguments")),
                    }
                    let args = self.tuple_items(&args, "NEWOBJ_EX's argument")?;
                    let obj = self.call(class, args)?;
                    self.push(obj);
                }
                op::INST => {
                    let module = self.take_line()?;
                    let name = self.take_line()?;
                    let class = self.global(module, name)?;
                    let args = self.pop_mark()?;
                    let obj = self.call(class, args)?;
                    self.push(obj);
                }
                op::OBJ => {
                    let mut items = self.pop_mark()?;
                    if items.is_empty() {
                        return Err(PthError::StackUnderflow { opcode, offset: self.op_at });
                    }
                    let class = items.remove(0);
                    let obj = self.call(class, items)?;
                    self.push(obj);
                }
                op::BUILD => {
                    let _state = self.pop()?;
                    // An OrderedDict's state is its attributes (a state dict's `_metadata`): nothing to keep.
                    match self.top()? {
                        Obj::Node(i) if matches!(self.arena[*i], Node::Dict(..)) => {}
                        other => {
                            let found = other.type_name(&self.arena);
                            return Err(self.malformed(format!("BUILD on a {found}")));
                        }
                    }
                }
                op::BINPERSID => {
                    let pid = self.pop()?;
                    let items = self.tuple_items(&pid, "the persistent id")?;
                    let storage = Rc::new(StorageRef::parse(&items, &self.arena)?);
                    self.storages.push(storage.clone());
                    self.push(Obj::Storage(storage));
                }
                other => return Err(PthError::UnsupportedOpcode { opcode: other, offset: self.op_at }),
            }
        }
    }

    fn text_or_bytes(&self, opcode: u8, bytes: &[u8]) -> Result<Obj, PthError> {
        match opcode {
            op::BINUNICODE | op::SHORT_BINUNICODE | op::BINUNICODE8 => self.str_obj(bytes),
            // Python 2 `str`: text if it decodes, else bytes.
            op::BINSTRING | op::SHORT_BINSTRING => {
                Ok(self.str_obj(bytes).unwrap_or_else(|_| Obj::Bytes(Rc::from(bytes))))
            }
            _ => Ok(Obj::Bytes(Rc::from(bytes))),
        }
    }
}

/// Limits on the tree built from a pickle.
pub(crate) struct Budget {
    pub max_depth: usize,
    /// Bytes left for tensor data, strings and byte strings.
    pub bytes_left: u64,
    pub bytes_limit: u64,
    /// Values left to build (a pickle that refers to one container many times could otherwise expand
    /// exponentially).
    pub nodes_left: u64,
    pub nodes_limit: u64,
}

impl Budget {
    fn spend_bytes(&mut self, n: u64, what: &str) -> Result<(), PthError> {
        if n > self.bytes_left {
            return Err(PthError::TooLarge { what: format!("{what} ({n} bytes)"), limit: self.bytes_limit });
        }
        self.bytes_left -= n;
        Ok(())
    }
}

/// Turns a [`Pickle`] into a [`Value`], copying tensors out of `storages` (root storage key to its bytes).
pub(crate) struct Converter<'a> {
    pub pickle: &'a Pickle,
    pub storages: &'a HashMap<String, &'a [u8]>,
    pub budget: &'a mut Budget,
}

impl Converter<'_> {
    pub fn convert(&mut self, obj: &Obj, depth: usize) -> Result<Value, PthError> {
        if self.budget.nodes_left == 0 {
            return Err(PthError::TooLarge {
                what: "the number of values in the pickle".into(),
                limit: self.budget.nodes_limit,
            });
        }
        self.budget.nodes_left -= 1;
        Ok(match obj {
            Obj::None => Value::None,
            Obj::Bool(b) => Value::Bool(*b),
            Obj::Int(i) => Value::Int(*i),
            Obj::BigInt(_, offset) => return Err(PthError::IntTooLarge { offset: *offset }),
            Obj::Float(f) => Value::Float(*f),
            Obj::Str(s) => {
                self.budget.spend_bytes(s.len() as u64, "a string")?;
                Value::Str(s.to_string())
            }
            Obj::Bytes(b) => {
                self.budget.spend_bytes(b.len() as u64, "a byte string")?;
                Value::Bytes(b.to_vec())
            }
            Obj::Global(g) => return Err(PthError::UnsupportedValue { what: g.describe() }),
            Obj::Storage(storage) => {
                // A bare storage (saved without a tensor): a 1-d tensor of all of it.
                let numel = storage.view.as_ref().map_or(storage.numel, |v| v.2);
                let numel = i64::try_from(numel).map_err(|_| PthError::NumelOverflow {
                    key: storage.key.clone(),
                    detail: format!("{numel} elements"),
                })?;
                let spec = TensorSpec {
                    storage: storage.clone(),
                    offset: 0,
                    size: Rc::new([numel]),
                    stride: Rc::new([1]),
                    requires_grad: false,
                    at: 0,
                };
                Value::Tensor(self.materialise(&spec)?)
            }
            Obj::Tensor(spec) => Value::Tensor(self.materialise(spec)?),
            Obj::Node(i) => {
                if depth >= self.budget.max_depth {
                    return Err(PthError::TooDeep { limit: self.budget.max_depth });
                }
                match &self.pickle.arena[*i] {
                    Node::List(items) => Value::List(self.convert_all(items, depth)?),
                    Node::Tuple(items) => Value::Tuple(self.convert_all(items, depth)?),
                    Node::Dict(items, _) => {
                        let mut out = Vec::new();
                        for (k, v) in items {
                            let k = self.convert(k, depth + 1)?;
                            let v = self.convert(v, depth + 1)?;
                            out.push((k, v));
                        }
                        Value::Dict(out)
                    }
                }
            }
        })
    }

    fn convert_all(&mut self, items: &[Obj], depth: usize) -> Result<Vec<Value>, PthError> {
        items.iter().map(|item| self.convert(item, depth + 1)).collect()
    }

    /// Copies a tensor out of its storage into contiguous row-major order, after checking every index it
    /// can reach against the storage's real length.
    fn materialise(&mut self, spec: &TensorSpec) -> Result<Tensor, PthError> {
        let storage = &spec.storage;
        let key = &storage.key;
        let dtype = storage.dtype;
        let el = dtype.size() as u64;
        let overflow = |detail: String| PthError::NumelOverflow { key: key.clone(), detail };
        let root = *self.storages.get(key).ok_or_else(|| PthError::MissingStorage { key: key.clone() })?;

        // The storage as the reference sees it: `numel` elements of `dtype`, maybe a view of part of them.
        let claimed =
            storage.numel.checked_mul(el).ok_or_else(|| overflow(format!("storage of {} elements", storage.numel)))?;
        if claimed > root.len() as u64 {
            return Err(PthError::StorageTooShort { key: key.clone(), needed: claimed, available: root.len() as u64 });
        }
        let mut region = &root[..claimed as usize];
        if let Some((_, offset, len)) = &storage.view {
            let end = offset.checked_add(*len).ok_or_else(|| overflow(format!("view {offset} + {len}")))?;
            if end > storage.numel {
                return Err(PthError::OutOfBounds {
                    key: key.clone(),
                    needed_elements: end,
                    storage_elements: storage.numel,
                });
            }
            region = &region[(offset * el) as usize..(end * el) as usize];
        }
        let storage_elements = region.len() as u64 / el;

        if spec.size.len() != spec.stride.len() {
            let (sizes, strides) = (spec.size.len(), spec.stride.len());
            return Err(PthError::Malformed {
                offset: spec.at,
                reason: format!("a tensor with {sizes} sizes and {strides} strides"),
            });
        }
        if spec.offset < 0 {
            return Err(PthError::NegativeOffset { key: key.clone(), value: spec.offset });
        }
        // One tensor may be referred to many times, each time built anew: its shape counts against the budget.
        self.budget.spend_bytes(8 * spec.size.len() as u64, &format!("the shape of a tensor on storage `{key}`"))?;
        let mut shape = Vec::with_capacity(spec.size.len());
        let mut numel: u64 = 1;
        // The largest element index the tensor reaches.
        let mut last = spec.offset as u64;
        for (&size, &stride) in spec.size.iter().zip(spec.stride.iter()) {
            if size < 0 {
                return Err(PthError::NegativeSize { key: key.clone(), value: size });
            }
            if stride < 0 {
                return Err(PthError::NegativeStride { key: key.clone(), value: stride });
            }
            let (size, stride) = (size as u64, stride as u64);
            numel = numel.checked_mul(size).ok_or_else(|| overflow(format!("shape {:?}", spec.size)))?;
            if size > 0 {
                let reach =
                    (size - 1).checked_mul(stride).ok_or_else(|| overflow(format!("stride {:?}", spec.stride)))?;
                last = last.checked_add(reach).ok_or_else(|| overflow(format!("stride {:?}", spec.stride)))?;
            }
            shape.push(size as usize);
        }
        if numel == 0 {
            return Ok(Tensor::from_parts(dtype, shape, Vec::new(), spec.requires_grad));
        }
        if last >= storage_elements {
            return Err(PthError::OutOfBounds { key: key.clone(), needed_elements: last + 1, storage_elements });
        }
        // `numel` may exceed the storage (stride 0 repeats elements), so the output is budgeted.
        let bytes = numel.checked_mul(el).ok_or_else(|| overflow(format!("shape {:?}", spec.size)))?;
        self.budget.spend_bytes(bytes, &format!("tensor on storage `{key}`"))?;

        let el = el as usize;
        let mut data = Vec::with_capacity(bytes as usize);
        let ndim = shape.len();
        let offset = spec.offset as usize;
        let strides: Vec<usize> = spec.stride.iter().map(|&s| s as usize).collect();
        // Copy the innermost dimension in one run when it is contiguous.
        let (run, outer) = match (shape.last(), strides.last()) {
            (Some(&n), Some(&1)) => (n, ndim - 1),
            _ => (1, ndim),
        };
        let mut index = vec![0usize; outer];
        loop {
            let start = offset + index.iter().zip(&strides).map(|(i, s)| i * s).sum::<usize>();
            data.extend_from_slice(&region[start * el..(start + run) * el]);
            let mut d = outer;
            loop {
                if d == 0 {
                    return Ok(Tensor::from_parts(dtype, shape, data, spec.requires_grad));
                }
                d -= 1;
                index[d] += 1;
                if index[d] < shape[d] {
                    break;
                }
                index[d] = 0;
            }
        }
    }
}
