//! What defines a run, so that a restart or an output folder can tell whether
//! it belongs to the same case: the case's canonical form (every key with its
//! default filled in, flattened to sorted `key = value` lines) without the keys
//! that only say how long to run or where to write (`title`, `numerical.steps`,
//! `numerical.time`, `numerical.check_every`, `numerical.rho_range`, `[output]`).
//! Two case files that differ only in layout, comments or those keys have the
//! same identity; `diff` names the keys that differ.
//!
//! Also the checksum of a checkpoint's data (FNV-1a over the 64-bit words).

use crate::case::Case;

/// Keys left out of the identity: how long a run goes and what it writes, not
/// what it computes. A restart may extend a run or change its output.
const NOT_IDENTITY: [&str; 6] = [
    "title",
    "numerical.steps",
    "numerical.time",
    "numerical.check_every",
    "numerical.rho_range",
    "output",
];

/// The canonical `key = value` lines of `case`, sorted.
pub fn canonical(case: &Case) -> Vec<String> {
    let value = toml::Value::try_from(case).expect("a parsed case serializes");
    let mut lines = Vec::new();
    flatten("", &value, &mut lines);
    lines.retain(|l| {
        let key = l.split(" = ").next().unwrap_or("");
        !NOT_IDENTITY
            .iter()
            .any(|k| key == *k || key.starts_with(&format!("{k}.")))
    });
    lines.sort();
    lines
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let key = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                flatten(&key, v, out);
            }
        }
        toml::Value::Array(a) if a.iter().any(|v| v.is_table()) => {
            for (i, v) in a.iter().enumerate() {
                flatten(&format!("{prefix}[{i}]"), v, out);
            }
        }
        other => out.push(format!("{prefix} = {other}")),
    }
}

/// The identity hash of `case` (FNV-1a of its canonical lines), as 16 hex digits.
pub fn hash(case: &Case) -> String {
    let mut h = Fnv::new();
    for l in canonical(case) {
        h.bytes(l.as_bytes());
        h.bytes(b"\n");
    }
    format!("{:016x}", h.0)
}

/// The keys whose values differ between `old` and `new`, as
/// `key: old -> new` (absent: `-`), in key order.
pub fn diff(old: &Case, new: &Case) -> Vec<String> {
    let split = |c: &Case| -> std::collections::BTreeMap<String, String> {
        canonical(c)
            .into_iter()
            .map(|l| {
                let (k, v) = l.split_once(" = ").unwrap_or((&l, ""));
                (k.to_string(), v.to_string())
            })
            .collect()
    };
    let (a, b) = (split(old), split(new));
    let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    keys.into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| {
            format!(
                "{k}: {} -> {}",
                a.get(k).map_or("-", |s| s.as_str()),
                b.get(k).map_or("-", |s| s.as_str())
            )
        })
        .collect()
}

/// 64-bit FNV-1a.
pub struct Fnv(pub u64);

impl Default for Fnv {
    fn default() -> Self {
        Self::new()
    }
}

impl Fnv {
    pub fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    pub fn bytes(&mut self, b: &[u8]) {
        for &x in b {
            self.0 ^= u64::from(x);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
    /// Words of f64, each as its 64 bits in one step (fast on large arrays; a
    /// changed bit anywhere changes the hash).
    pub fn f64s(&mut self, v: &[f64]) {
        for &x in v {
            self.0 ^= x.to_bits();
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
            self.0 ^= self.0 >> 29;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BASE: &str = "title = \"a\"\n[physical]\nwidth = 1.0e-3\nlength = 2.0e-3\nvelocity = 1.0\nvelocity_kind = \"mean\"\nreynolds = 20.0\n[numerical]\ncells_across = 10\nlattice_velocity = 0.05\nsteps = 10\n";

    #[test]
    fn layout_steps_and_output_do_not_change_the_identity() {
        let a = Case::parse(BASE).unwrap();
        let b = Case::parse(&format!(
            "# a comment\n{}\n[output]\nevery = 5\n",
            BASE.replace("steps = 10", "steps = 99")
                .replace("title = \"a\"", "title = \"b\"")
        ))
        .unwrap();
        assert_eq!(hash(&a), hash(&b));
        assert!(diff(&a, &b).is_empty());
    }

    #[test]
    fn physics_changes_are_named() {
        let a = Case::parse(BASE).unwrap();
        let b = Case::parse(
            &BASE
                .replace("reynolds = 20.0", "reynolds = 91.1")
                .replace("steps = 10", "steps = 10\ncollision = \"trt\""),
        )
        .unwrap();
        assert_ne!(hash(&a), hash(&b));
        let d = diff(&a, &b);
        assert_eq!(
            d,
            vec![
                "numerical.collision: \"bgk\" -> \"trt\"".to_string(),
                "physical.reynolds: 20.0 -> 91.1".to_string()
            ]
        );
    }

    #[test]
    fn checksum_sees_one_bit() {
        let v: Vec<f64> = vec![1.0, 2.0, 3.0];
        let mut w = v.clone();
        w[1] = f64::from_bits(w[1].to_bits() ^ 1);
        let (mut a, mut b) = (Fnv::new(), Fnv::new());
        a.f64s(&v);
        b.f64s(&w);
        assert_ne!(a.0, b.0);
    }
}
