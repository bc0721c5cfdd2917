//! A small pickle reader (protocols 2-5), enough for what NumPy writes into object arrays:
//! dicts, lists, tuples, strings, numbers, and NumPy arrays and scalars rebuilt through
//! `numpy.core.multiarray._reconstruct` / `scalar`. It builds values only; it never runs code.

use std::cell::RefCell;
use std::collections::BTreeMap;
use std::rc::Rc;

/// A decoded Python value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Bytes(Vec<u8>),
    List(Vec<Value>),
    Tuple(Vec<Value>),
    Dict(Vec<(Value, Value)>),
    /// A NumPy array: dtype string (e.g. `<f4`), shape, raw little-endian data or, for object
    /// arrays, its elements.
    Array {
        dtype: String,
        shape: Vec<usize>,
        data: Vec<u8>,
        objects: Vec<Value>,
    },
    /// A global we do not interpret (module, name).
    Global(String, String),
    /// `callable(*args)` we do not interpret.
    Call(Box<Value>, Vec<Value>),
}

impl Value {
    pub fn get(&self, key: &str) -> Option<&Value> {
        match self {
            Value::Dict(items) => items
                .iter()
                .find(|(k, _)| matches!(k, Value::Str(s) if s == key))
                .map(|(_, v)| v),
            _ => None,
        }
    }
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::Str(s) => Some(s),
            _ => None,
        }
    }
    pub fn as_i64(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            Value::Bool(b) => Some(*b as i64),
            Value::Float(f) if f.fract() == 0.0 => Some(*f as i64),
            _ => None,
        }
    }
    /// Elements of a list, tuple or 1-d object array.
    pub fn items(&self) -> Option<&[Value]> {
        match self {
            Value::List(v) | Value::Tuple(v) => Some(v),
            Value::Array { objects, .. } if !objects.is_empty() => Some(objects),
            _ => None,
        }
    }
    /// A 0-d object array unwrapped (what `np.load(...).item()` returns).
    pub fn item(&self) -> &Value {
        match self {
            Value::Array { objects, shape, .. } if shape.is_empty() && objects.len() == 1 => {
                &objects[0]
            }
            other => other,
        }
    }
}

/// Stack entries: containers are shared so that memoised references see later appends.
#[derive(Debug, Clone)]
enum Slot {
    Mark,
    V(Rc<RefCell<Value>>),
}

fn new(v: Value) -> Slot {
    Slot::V(Rc::new(RefCell::new(v)))
}

fn snapshot(s: &Slot) -> Result<Value, String> {
    match s {
        Slot::V(v) => Ok(v.borrow().clone()),
        Slot::Mark => Err("unexpected MARK".into()),
    }
}

struct Reader<'a> {
    b: &'a [u8],
    i: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let s = self.b.get(self.i..self.i + n).ok_or("pickle truncated")?;
        self.i += n;
        Ok(s)
    }
    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }
    fn u16(&mut self) -> Result<usize, String> {
        let s = self.take(2)?;
        Ok(u16::from_le_bytes([s[0], s[1]]) as usize)
    }
    fn u32(&mut self) -> Result<usize, String> {
        let s = self.take(4)?;
        Ok(u32::from_le_bytes([s[0], s[1], s[2], s[3]]) as usize)
    }
    fn u64(&mut self) -> Result<usize, String> {
        let s = self.take(8)?;
        Ok(u64::from_le_bytes(s.try_into().expect("8 bytes")) as usize)
    }
    fn line(&mut self) -> Result<String, String> {
        let end = self.b[self.i..]
            .iter()
            .position(|c| *c == b'\n')
            .ok_or("pickle truncated")?;
        let s = String::from_utf8_lossy(&self.b[self.i..self.i + end]).to_string();
        self.i += end + 1;
        Ok(s)
    }
}

fn text(bytes: &[u8]) -> Result<Value, String> {
    Ok(Value::Str(
        std::str::from_utf8(bytes)
            .map_err(|_| "invalid UTF-8 in pickle string")?
            .to_string(),
    ))
}

fn dtype_of(v: &Value) -> String {
    match v {
        Value::Call(f, args) if matches!(**f, Value::Global(ref m, ref n) if m == "numpy" && n == "dtype") =>
        {
            let name = args.first().and_then(Value::as_str).unwrap_or("");
            match name {
                "f8" => "<f8".into(),
                "f4" => "<f4".into(),
                "i8" => "<i8".into(),
                "i4" => "<i4".into(),
                "u1" => "|u1".into(),
                "b1" => "|b1".into(),
                n if n.starts_with('O') => "|O".into(),
                n => n.into(),
            }
        }
        Value::Str(s) => s.clone(),
        _ => String::new(),
    }
}

fn scalar_from_bytes(dtype: &str, raw: &[u8]) -> Value {
    let arr = |n: usize| -> Option<&[u8]> { raw.get(..n) };
    match dtype {
        "<f8" => arr(8).map_or(Value::None, |b| {
            Value::Float(f64::from_le_bytes(b.try_into().expect("8")))
        }),
        "<f4" => arr(4).map_or(Value::None, |b| {
            Value::Float(f32::from_le_bytes(b.try_into().expect("4")) as f64)
        }),
        "<i8" => arr(8).map_or(Value::None, |b| {
            Value::Int(i64::from_le_bytes(b.try_into().expect("8")))
        }),
        "<i4" => arr(4).map_or(Value::None, |b| {
            Value::Int(i32::from_le_bytes(b.try_into().expect("4")) as i64)
        }),
        "|u1" => raw.first().map_or(Value::None, |b| Value::Int(*b as i64)),
        "|b1" => raw.first().map_or(Value::None, |b| Value::Bool(*b != 0)),
        _ => Value::Bytes(raw.to_vec()),
    }
}

/// `obj.__setstate__(state)` for the NumPy objects we know; others keep their call form.
fn build(obj: Value, state: Value) -> Value {
    match obj {
        Value::Call(f, args) if matches!(*f, Value::Global(ref m, ref n) if m.starts_with("numpy") && n == "_reconstruct") =>
        {
            let _ = args;
            // state = (version, shape, dtype, is_fortran, rawdata or list of objects)
            let s = state.items().map(|v| v.to_vec()).unwrap_or_default();
            let shape = s
                .get(1)
                .and_then(|v| v.items())
                .map(|v| {
                    v.iter()
                        .filter_map(|x| x.as_i64())
                        .map(|x| x as usize)
                        .collect()
                })
                .unwrap_or_default();
            let dtype = s.get(2).map(dtype_of).unwrap_or_default();
            match s.get(4) {
                Some(Value::Bytes(b)) => Value::Array {
                    dtype,
                    shape,
                    data: b.clone(),
                    objects: Vec::new(),
                },
                Some(Value::Str(st)) => Value::Array {
                    dtype,
                    shape,
                    data: st.chars().map(|c| c as u32 as u8).collect(),
                    objects: Vec::new(),
                },
                Some(v) => Value::Array {
                    dtype,
                    shape,
                    data: Vec::new(),
                    objects: v.items().map(|x| x.to_vec()).unwrap_or_default(),
                },
                None => Value::Array {
                    dtype,
                    shape,
                    data: Vec::new(),
                    objects: Vec::new(),
                },
            }
        }
        other => other,
    }
}

fn reduce(f: Value, args: Vec<Value>) -> Value {
    if let Value::Global(m, n) = &f
        && m.starts_with("numpy")
        && n == "scalar"
    {
        let dtype = args.first().map(dtype_of).unwrap_or_default();
        if let Some(Value::Bytes(raw)) = args.get(1) {
            return scalar_from_bytes(&dtype, raw);
        }
        if let Some(Value::Str(s)) = args.get(1) {
            let raw: Vec<u8> = s.chars().map(|c| c as u32 as u8).collect();
            return scalar_from_bytes(&dtype, &raw);
        }
    }
    Value::Call(Box::new(f), args)
}

/// Decodes a pickle.
pub fn load(bytes: &[u8]) -> Result<Value, String> {
    let mut r = Reader { b: bytes, i: 0 };
    let mut stack: Vec<Slot> = Vec::new();
    let mut memo: BTreeMap<usize, Slot> = BTreeMap::new();
    let pop = |stack: &mut Vec<Slot>| {
        stack
            .pop()
            .ok_or_else(|| "pickle stack underflow".to_string())
    };
    let pop_mark = |stack: &mut Vec<Slot>| -> Result<Vec<Value>, String> {
        let at = stack
            .iter()
            .rposition(|s| matches!(s, Slot::Mark))
            .ok_or("no MARK on the stack")?;
        let items = stack.split_off(at + 1);
        stack.pop();
        items.iter().map(snapshot).collect()
    };
    loop {
        let op = r.u8()?;
        match op {
            0x80 => {
                r.u8()?;
            }
            0x95 => {
                r.u64()?;
            }
            b'.' => return snapshot(&pop(&mut stack)?),
            b'(' => stack.push(Slot::Mark),
            b'N' => stack.push(new(Value::None)),
            0x88 => stack.push(new(Value::Bool(true))),
            0x89 => stack.push(new(Value::Bool(false))),
            b'K' => stack.push(new(Value::Int(r.u8()? as i64))),
            b'M' => stack.push(new(Value::Int(r.u16()? as i64))),
            b'J' => {
                let s = r.take(4)?;
                stack.push(new(Value::Int(
                    i32::from_le_bytes(s.try_into().expect("4 bytes")) as i64,
                )));
            }
            0x8a => {
                let n = r.u8()? as usize;
                let s = r.take(n)?;
                let mut v: i64 = 0;
                for (k, b) in s.iter().enumerate().take(8) {
                    v |= (*b as i64) << (8 * k);
                }
                if n > 0 && n < 8 && s[n - 1] & 0x80 != 0 {
                    v -= 1i64 << (8 * n);
                }
                stack.push(new(Value::Int(v)));
            }
            b'G' => {
                let s = r.take(8)?;
                stack.push(new(Value::Float(f64::from_be_bytes(
                    s.try_into().expect("8 bytes"),
                ))));
            }
            b'X' => {
                let n = r.u32()?;
                stack.push(new(text(r.take(n)?)?));
            }
            0x8c => {
                let n = r.u8()? as usize;
                stack.push(new(text(r.take(n)?)?));
            }
            0x8d => {
                let n = r.u64()?;
                stack.push(new(text(r.take(n)?)?));
            }
            b'C' => {
                let n = r.u8()? as usize;
                stack.push(new(Value::Bytes(r.take(n)?.to_vec())));
            }
            b'B' => {
                let n = r.u32()?;
                stack.push(new(Value::Bytes(r.take(n)?.to_vec())));
            }
            0x8e => {
                let n = r.u64()?;
                stack.push(new(Value::Bytes(r.take(n)?.to_vec())));
            }
            b'U' => {
                let n = r.u8()? as usize;
                stack.push(new(Value::Str(
                    r.take(n)?.iter().map(|c| *c as char).collect(),
                )));
            }
            b'T' => {
                let n = r.u32()?;
                stack.push(new(Value::Str(
                    r.take(n)?.iter().map(|c| *c as char).collect(),
                )));
            }
            b')' => stack.push(new(Value::Tuple(Vec::new()))),
            0x85..=0x87 => {
                let n = (op - 0x84) as usize;
                if stack.len() < n {
                    return Err("pickle stack underflow".into());
                }
                let items = stack.split_off(stack.len() - n);
                stack.push(new(Value::Tuple(
                    items.iter().map(snapshot).collect::<Result<_, _>>()?,
                )));
            }
            b't' => {
                let items = pop_mark(&mut stack)?;
                stack.push(new(Value::Tuple(items)));
            }
            b']' => stack.push(new(Value::List(Vec::new()))),
            b'l' => {
                let items = pop_mark(&mut stack)?;
                stack.push(new(Value::List(items)));
            }
            b'}' => stack.push(new(Value::Dict(Vec::new()))),
            b'd' => {
                let items = pop_mark(&mut stack)?;
                stack.push(new(Value::Dict(
                    items
                        .chunks(2)
                        .filter(|c| c.len() == 2)
                        .map(|c| (c[0].clone(), c[1].clone()))
                        .collect(),
                )));
            }
            0x8f => stack.push(new(Value::List(Vec::new()))),
            b'a' => {
                let v = snapshot(&pop(&mut stack)?)?;
                match stack.last() {
                    Some(Slot::V(l)) => {
                        if let Value::List(items) = &mut *l.borrow_mut() {
                            items.push(v);
                        }
                    }
                    _ => return Err("APPEND without a list".into()),
                }
            }
            b'e' | 0x90 => {
                let items = pop_mark(&mut stack)?;
                match stack.last() {
                    Some(Slot::V(l)) => {
                        if let Value::List(v) = &mut *l.borrow_mut() {
                            v.extend(items);
                        }
                    }
                    _ => return Err("APPENDS without a list".into()),
                }
            }
            b's' => {
                let v = snapshot(&pop(&mut stack)?)?;
                let k = snapshot(&pop(&mut stack)?)?;
                match stack.last() {
                    Some(Slot::V(d)) => {
                        if let Value::Dict(items) = &mut *d.borrow_mut() {
                            items.push((k, v));
                        }
                    }
                    _ => return Err("SETITEM without a dict".into()),
                }
            }
            b'u' => {
                let items = pop_mark(&mut stack)?;
                match stack.last() {
                    Some(Slot::V(d)) => {
                        if let Value::Dict(v) = &mut *d.borrow_mut() {
                            v.extend(
                                items
                                    .chunks(2)
                                    .filter(|c| c.len() == 2)
                                    .map(|c| (c[0].clone(), c[1].clone())),
                            );
                        }
                    }
                    _ => return Err("SETITEMS without a dict".into()),
                }
            }
            b'c' => {
                let module = r.line()?;
                let name = r.line()?;
                stack.push(new(Value::Global(module, name)));
            }
            0x93 => {
                let name = snapshot(&pop(&mut stack)?)?;
                let module = snapshot(&pop(&mut stack)?)?;
                stack.push(new(Value::Global(
                    module.as_str().unwrap_or("").into(),
                    name.as_str().unwrap_or("").into(),
                )));
            }
            b'R' | 0x81 => {
                let args = snapshot(&pop(&mut stack)?)?;
                let f = snapshot(&pop(&mut stack)?)?;
                stack.push(new(reduce(
                    f,
                    args.items().map(|a| a.to_vec()).unwrap_or_default(),
                )));
            }
            b'b' => {
                let state = snapshot(&pop(&mut stack)?)?;
                let obj = pop(&mut stack)?;
                let built = build(snapshot(&obj)?, state);
                if let Slot::V(cell) = &obj {
                    *cell.borrow_mut() = built;
                }
                stack.push(obj);
            }
            b'q' => {
                let k = r.u8()? as usize;
                memo.insert(k, stack.last().cloned().ok_or("BINPUT on an empty stack")?);
            }
            b'r' => {
                let k = r.u32()?;
                memo.insert(
                    k,
                    stack
                        .last()
                        .cloned()
                        .ok_or("LONG_BINPUT on an empty stack")?,
                );
            }
            0x94 => {
                let k = memo.len();
                memo.insert(k, stack.last().cloned().ok_or("MEMOIZE on an empty stack")?);
            }
            b'h' => {
                let k = r.u8()? as usize;
                stack.push(memo.get(&k).cloned().ok_or("BINGET of an unknown memo")?);
            }
            b'j' => {
                let k = r.u32()?;
                stack.push(
                    memo.get(&k)
                        .cloned()
                        .ok_or("LONG_BINGET of an unknown memo")?,
                );
            }
            b'0' => {
                pop(&mut stack)?;
            }
            other => {
                return Err(format!(
                    "unsupported pickle opcode 0x{other:02x} at byte {}",
                    r.i - 1
                ));
            }
        }
    }
}
