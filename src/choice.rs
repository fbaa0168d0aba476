//! Scene keys that take one of a few words (`physics.engine = "analytic"`): [`choice!`] makes
//! an enum of them whose serde form is the word, refused with the words allowed.

/// An enum of words: `choice! { pub enum Engine { Rapier = "rapier", Analytic = "analytic" } }`.
/// It (de)serializes as its word; another word is refused with
/// `expected one of "rapier", "analytic", found "x"` (the key named by the scene loader).
/// Matches on it are exhaustive: no string compared, no `_ =>` that silently means "hold".
#[macro_export]
macro_rules! choice {
    ($(#[$m:meta])* $vis:vis enum $name:ident {
        $($(#[$vm:meta])* $variant:ident = $word:literal),+ $(,)?
    }) => {
        $(#[$m])*
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        $vis enum $name { $($(#[$vm])* $variant),+ }

        impl $name {
            /// Every value, in declaration order.
            pub const ALL: &'static [$name] = &[$($name::$variant),+];

            /// The word of the scene file.
            pub fn as_str(self) -> &'static str {
                match self { $($name::$variant => $word),+ }
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.as_str())
            }
        }

        impl std::str::FromStr for $name {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                match s {
                    $($word => Ok($name::$variant),)+
                    other => Err(format!(
                        "expected one of {}, found {other:?}",
                        [$(concat!("\"", $word, "\"")),+].join(", ")
                    )),
                }
            }
        }

        /// `status == "completed"` reads as the file does.
        impl PartialEq<&str> for $name {
            fn eq(&self, other: &&str) -> bool {
                self.as_str() == *other
            }
        }

        impl serde::Serialize for $name {
            fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                s.serialize_str(self.as_str())
            }
        }

        impl<'de> serde::Deserialize<'de> for $name {
            fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
                let s = String::deserialize(d)?;
                s.parse().map_err(serde::de::Error::custom)
            }
        }
    };
}

#[cfg(test)]
mod tests {
    crate::choice! {
        /// Two words.
        enum Pair { One = "one", Two = "two" }
    }

    #[test]
    fn words_round_trip_and_others_are_refused_with_the_words() {
        for p in Pair::ALL {
            assert_eq!(p.as_str().parse::<Pair>(), Ok(*p));
            let json = serde_json::to_string(p).unwrap();
            assert_eq!(serde_json::from_str::<Pair>(&json).unwrap(), *p);
        }
        let e = "three".parse::<Pair>().unwrap_err();
        assert_eq!(e, r#"expected one of "one", "two", found "three""#);
        let e = serde_json::from_str::<Pair>("\"One\"")
            .unwrap_err()
            .to_string();
        assert!(e.contains(r#""one", "two""#), "{e}");
    }
}
