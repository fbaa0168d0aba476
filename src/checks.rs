//! The range checks a parameter block runs on itself, next to its `Default`, with the keys
//! taken from its own field names (`check_fields!`), so that a refusal names exactly the key a
//! scene writes. `scene::validate` reports a refusal under the block's table (`gains.<field>`)
//! with the file's name; what needs more than one block (the step, the graph, the URDF) stays
//! there.

/// A field out of its range: its name within its block and what was expected.
#[derive(Clone, Debug, PartialEq)]
pub struct Refusal {
    pub field: &'static str,
    pub expected: String,
}

/// A block's check: `Ok`, or its first field out of range.
pub type Checked = Result<(), Refusal>;

/// `v` finite and > 0.
pub fn positive(field: &'static str, v: f64) -> Checked {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Refusal {
            field,
            expected: format!("expected a finite number > 0, found {v}"),
        })
    }
}

/// `v` finite and ≥ 0.
pub fn non_negative(field: &'static str, v: f64) -> Checked {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(Refusal {
            field,
            expected: format!("expected a finite number ≥ 0, found {v}"),
        })
    }
}

/// `check_fields!(self; positive: [a, b]; non_negative: [c])`: each listed `f64` field of
/// `self` in its range, in the order listed, the refusal named by the field itself.
#[macro_export]
macro_rules! check_fields {
    ($s:expr; positive: [$($p:ident),* $(,)?]; non_negative: [$($n:ident),* $(,)?]) => {{
        $( $crate::checks::positive(stringify!($p), $s.$p)?; )*
        $( $crate::checks::non_negative(stringify!($n), $s.$n)?; )*
        Ok(())
    }};
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Block {
        a: f64,
        b: f64,
    }

    impl Block {
        fn check(&self) -> Checked {
            check_fields!(self; positive: [a]; non_negative: [b])
        }
    }

    #[test]
    fn a_refusal_names_the_field_as_written() {
        assert_eq!(Block { a: 1.0, b: 0.0 }.check(), Ok(()));
        let r = Block { a: 0.0, b: 0.0 }.check().unwrap_err();
        assert_eq!(r.field, "a");
        assert_eq!(r.expected, "expected a finite number > 0, found 0");
        let r = Block {
            a: 1.0,
            b: f64::NAN,
        }
        .check()
        .unwrap_err();
        assert_eq!(
            (r.field, r.expected.as_str()),
            ("b", "expected a finite number ≥ 0, found NaN")
        );
    }
}
