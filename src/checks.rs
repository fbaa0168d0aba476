//! The checks a parameter block runs on itself, next to its `Default`, with the keys taken
//! from its own field names (`check_fields!`), so that a refusal names exactly the key a scene
//! writes. `scene::validate` reports a refusal under the block's table (`team.<field>`,
//! `gains.<field>`, …) with the file's name; what needs more than one block (the step against
//! the duration, the grasps inside the object, the graph, the URDF) stays there.

/// A field out of its range: its key within its block (`n`, `formation.standoff_m`, `m_v[2]`)
/// and what was expected.
#[derive(Clone, Debug, PartialEq)]
pub struct Refusal {
    pub field: String,
    pub expected: String,
}

impl Refusal {
    pub fn new(field: impl Into<String>, expected: impl Into<String>) -> Refusal {
        Refusal {
            field: field.into(),
            expected: expected.into(),
        }
    }

    /// The same refusal with its key inside table `table` (`formation` → `formation.<field>`).
    pub fn within(self, table: &str) -> Refusal {
        Refusal {
            field: format!("{table}.{}", self.field),
            ..self
        }
    }
}

/// A block's check: `Ok`, or its first field out of range.
pub type Checked = Result<(), Refusal>;

/// `v` finite and > 0.
pub fn positive(field: &str, v: &f64) -> Checked {
    if v.is_finite() && *v > 0.0 {
        Ok(())
    } else {
        Err(Refusal::new(
            field,
            format!("expected a finite number > 0, found {v}"),
        ))
    }
}

/// `v` finite and ≥ 0.
pub fn non_negative(field: &str, v: &f64) -> Checked {
    if v.is_finite() && *v >= 0.0 {
        Ok(())
    } else {
        Err(Refusal::new(
            field,
            format!("expected a finite number ≥ 0, found {v}"),
        ))
    }
}

/// `v`, where it is set, finite and ≥ 0 (a key whose default is derived).
pub fn non_negative_if_set(field: &str, v: &Option<f64>) -> Checked {
    v.as_ref().map_or(Ok(()), |v| non_negative(field, v))
}

/// Every entry finite (positions, angles).
pub fn finite_entries<V: AsRef<[f64]> + ?Sized>(field: &str, v: &V) -> Checked {
    match v.as_ref().iter().find(|x| !x.is_finite()) {
        None => Ok(()),
        Some(x) => Err(Refusal::new(
            field,
            format!("expected finite numbers, found {x}"),
        )),
    }
}

/// Every entry finite and ≥ 0 (a vector of gains).
pub fn non_negative_entries<V: AsRef<[f64]> + ?Sized>(field: &str, v: &V) -> Checked {
    match v.as_ref().iter().find(|x| !x.is_finite() || **x < 0.0) {
        None => Ok(()),
        Some(x) => Err(Refusal::new(
            field,
            format!("expected finite entries ≥ 0, found {x}"),
        )),
    }
}

/// Every entry finite and > 0, the refusal naming the entry (`field[k]`).
pub fn positive_entries<V: AsRef<[f64]> + ?Sized>(field: &str, v: &V) -> Checked {
    for (k, x) in v.as_ref().iter().enumerate() {
        positive(&format!("{field}[{k}]"), x)?;
    }
    Ok(())
}

/// `v` in `[lo, hi)` (`what` names the quantity: "a probability", "a relative error").
pub fn in_half_open(field: &str, v: f64, lo: f64, hi: f64, what: &str) -> Checked {
    if (lo..hi).contains(&v) {
        Ok(())
    } else {
        Err(Refusal::new(
            field,
            format!("expected {what} in [{lo}, {hi}), found {v}"),
        ))
    }
}

/// `check_fields!(self; positive: [a, b]; non_negative: [c]; finite_entries: [p])`: each
/// listed field of `self` checked by the function of that name in this module, in the order
/// listed, the refusal named by the field itself.
#[macro_export]
macro_rules! check_fields {
    ($s:expr; $($kind:ident: [$($f:ident),* $(,)?]);* $(;)?) => {{
        $( $( $crate::checks::$kind(stringify!($f), &$s.$f)?; )* )*
        Ok(())
    }};
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Clone, Copy)]
    struct Block {
        a: f64,
        b: f64,
        v: [f64; 2],
    }

    impl Block {
        fn check(&self) -> Checked {
            check_fields!(self; positive: [a]; non_negative: [b]; positive_entries: [v])
        }
    }

    #[test]
    fn a_refusal_names_the_field_as_written() {
        let ok = Block {
            a: 1.0,
            b: 0.0,
            v: [1.0, 2.0],
        };
        assert_eq!(ok.check(), Ok(()));
        let r = Block { a: 0.0, ..ok }.check().unwrap_err();
        assert_eq!(r.field, "a");
        assert_eq!(r.expected, "expected a finite number > 0, found 0");
        let r = Block { b: f64::NAN, ..ok }.check().unwrap_err();
        assert_eq!(
            (r.field.as_str(), r.expected.as_str()),
            ("b", "expected a finite number ≥ 0, found NaN")
        );
        let r = Block {
            v: [1.0, -1.0],
            ..ok
        }
        .check()
        .unwrap_err();
        assert_eq!(r.field, "v[1]");
        assert_eq!(r.within("gains").field, "gains.v[1]");
    }
}
