//! Generated blocks of measured figures in the docs and the README. A test that measures
//! figures publishes them as a markdown block between `<!-- generated:NAME (…) -->` and
//! `<!-- end:NAME -->` in a page; the committed block must be what the test measures, so a
//! page cannot drift from the code. `COMANIP_BLESS=1` rewrites the blocks.
//!
//! The figures are printed to three significant digits. A platform's libm may round a last
//! bit differently, so a number of the committed block may differ from the fresh one by one
//! unit in its last printed digit; anything else (another word, another number) fails.

use std::sync::Mutex;

/// One block at a time per test binary: two tests of one binary may publish into one page.
static PAGES: Mutex<()> = Mutex::new(());

/// `x` to three significant digits (`1.23`, `0.0456`, `123`, `1.93e-15` below 1e-3; `–` for
/// none).
pub fn sig3(x: Option<f64>) -> String {
    match x {
        Some(v) if v.is_finite() => {
            if v == 0.0 {
                return "0".into();
            }
            if v.abs() < 1e-3 {
                return format!("{v:.2e}");
            }
            let digits = 2 - v.abs().log10().floor() as i32;
            if digits > 0 {
                format!("{v:.*}", digits as usize)
            } else {
                format!("{v:.0}")
            }
        }
        Some(v) => format!("{v}"),
        None => "–".into(),
    }
}

/// The tokens of a block: numbers (with the power of ten of their last printed digit, negated)
/// and the words between them.
pub fn tokens(s: &str) -> Vec<(Option<(f64, i32)>, String)> {
    let mut out = vec![];
    let mut word = String::new();
    let chars: Vec<char> = s.chars().collect();
    let mut i = 0;
    while i < chars.len() {
        let c = chars[i];
        let starts_number = c.is_ascii_digit()
            && !word
                .chars()
                .last()
                .is_some_and(|p| p.is_alphanumeric() || p == '_');
        if starts_number {
            let start = i;
            while i < chars.len() && (chars[i].is_ascii_digit() || chars[i] == '.') {
                i += 1;
            }
            // A trailing '.' ends a sentence, not the number.
            while i > start + 1 && chars[i - 1] == '.' {
                i -= 1;
            }
            let mantissa: String = chars[start..i].iter().collect();
            let mut exponent = 0i32;
            let mut text = mantissa.clone();
            // An exponent: e, an optional sign, digits.
            let mut j = i;
            if j < chars.len() && chars[j] == 'e' {
                j += 1;
                if j < chars.len() && (chars[j] == '-' || chars[j] == '+') {
                    j += 1;
                }
                let digits_from = j;
                while j < chars.len() && chars[j].is_ascii_digit() {
                    j += 1;
                }
                if j > digits_from {
                    let e: String = chars[i + 1..j].iter().collect();
                    exponent = e.parse().unwrap_or(0);
                    text = chars[start..j].iter().collect();
                    i = j;
                }
            }
            if !word.is_empty() {
                out.push((None, std::mem::take(&mut word)));
            }
            let decimals = mantissa.split_once('.').map_or(0, |(_, d)| d.len()) as i32;
            let value = text.parse::<f64>().ok();
            out.push((value.map(|v| (v, decimals - exponent)), text));
            continue;
        }
        word.push(c);
        i += 1;
    }
    if !word.is_empty() {
        out.push((None, word));
    }
    out
}

/// Whether `committed` is `fresh` up to one unit in the last printed digit of its numbers.
pub fn same_figures(committed: &str, fresh: &str) -> Result<(), String> {
    let (a, b) = (tokens(committed), tokens(fresh));
    if a.len() != b.len() {
        return Err(format!(
            "{} tokens committed, {} measured",
            a.len(),
            b.len()
        ));
    }
    for ((na, ta), (nb, tb)) in a.iter().zip(&b) {
        match (na, nb) {
            (Some((x, da)), Some((y, db))) if da == db => {
                let unit = 10f64.powi(-*da);
                if (x - y).abs() > unit * 1.000001 {
                    return Err(format!("{ta} committed, {tb} measured"));
                }
            }
            _ if ta == tb => {}
            _ => return Err(format!("`{ta}` committed, `{tb}` measured")),
        }
    }
    Ok(())
}

/// Publishes `body` as block `name` of `page` (a path in the repository), made by `test`
/// (the command that regenerates it is named in the block's marker and in a failure).
pub fn publish(page: &str, name: &str, test: &str, body: &str) {
    let _one = PAGES.lock().unwrap_or_else(|e| e.into_inner());
    let path = super::repo().join(page);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{page}: {e}"));
    let begin_tag = format!("<!-- generated:{name} ");
    let end_tag = format!("<!-- end:{name} -->");
    let begin = text
        .find(&begin_tag)
        .unwrap_or_else(|| panic!("{page} has no block `{begin_tag}…` to hold {name}"));
    let body_start = begin + text[begin..].find("-->\n").expect("the marker closes") + 4;
    let end = text[body_start..]
        .find(&end_tag)
        .map(|e| body_start + e)
        .unwrap_or_else(|| panic!("{page}: block {name} has no `{end_tag}`"));
    let committed = &text[body_start..end];
    let marker = format!("<!-- generated:{name} (by {test}; COMANIP_BLESS=1 rewrites it) -->\n");
    let fresh = format!("{}\n", body.trim_end());
    if std::env::var_os("COMANIP_BLESS").is_some() {
        let new = format!("{}{marker}{fresh}{}", &text[..begin], &text[end..]);
        std::fs::write(&path, new).unwrap_or_else(|e| panic!("{page}: {e}"));
        println!("wrote block {name} of {page}");
        return;
    }
    println!("block {name} of {page}, as measured:\n{fresh}");
    if let Err(why) = same_figures(committed, &fresh) {
        panic!(
            "{page}, block {name}, is not what the test measures ({why}); regenerate it with \
             COMANIP_BLESS=1 cargo test --release {test}"
        );
    }
}
