//! Parser robustness: random and mutated scene files — deleted, duplicated, truncated and
//! garbage lines, numbers replaced by extremes (±1e308, 1e-320, 0, −0, 1e19, NaN words), random
//! bytes — never panic the loader or the validation: each is either built or refused with a
//! message that names the scene.
//!
//! proptest runs here without its `std` feature (so the tests reuse the program's build, see
//! Cargo.toml): its random source is then a fixed seed, every run tries the same cases, and a
//! case that once failed is kept as a plain test below.

use beadmill::scene::{self, presets, SceneSource};
use proptest::prelude::*;

const EXTREMES: &[&str] = &[
    "1e308",
    "-1e308",
    "1e-320",
    "0",
    "-0.0",
    "18446744073709551617",
    "nan",
    "inf",
    "-1",
    "\"x\"",
    "[]",
    "{}",
    "true",
];

/// Small presets only: a mutation must not be able to ask for a 128,000-bead fill every case.
const SCENES: &[&str] = &["two-beads", "wall-impact", "drum", "ls1-small"];

fn check(text: String) -> Result<(), TestCaseError> {
    let source = SceneSource {
        origin: "fuzzed.toml".into(),
        text,
    };
    let outcome = std::panic::catch_unwind(|| match scene::load(&source, &[]) {
        Ok(sc) => sc
            .build(&source)
            .map(|b| b.world.beads.len())
            .map_err(|e| e.to_string()),
        Err(e) => Err(e.to_string()),
    });
    match outcome {
        Err(_) => Err(TestCaseError::fail(format!(
            "panicked on:\n{}",
            source.text
        ))),
        Ok(Err(msg)) => {
            prop_assert!(
                msg.contains("fuzzed.toml"),
                "message without the file: {msg}"
            );
            Ok(())
        }
        Ok(Ok(n)) => {
            prop_assert!(n > 0);
            Ok(())
        }
    }
}

/// Characters of a garbage line: keys, tables, numbers, strings.
const GARBAGE: &str = "abcdefghijklmnopqrstuvwxyz_.[]={} 0123456789\"-";
/// Characters of random scene text: the garbage ones, line breaks and exponents.
const TOML_ISH: &str = "abcdefghijklmnopqrstuvwxyz_.[]={}\n 0123456789\"e+-";

/// Strings of up to `max` characters drawn from `chars`.
fn text_of(chars: &'static str, max: usize) -> impl Strategy<Value = String> {
    let chars: Vec<char> = chars.chars().collect();
    proptest::collection::vec(proptest::sample::select(chars), 0..=max)
        .prop_map(|v| v.into_iter().collect())
}

#[derive(Clone, Debug)]
enum Mutation {
    Delete(usize),
    Duplicate(usize),
    Truncate(usize),
    Number(usize, usize),
    Garbage(usize, String),
    Bytes(usize, Vec<u8>),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        any::<usize>().prop_map(Mutation::Delete),
        any::<usize>().prop_map(Mutation::Duplicate),
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), 0..EXTREMES.len()).prop_map(|(a, b)| Mutation::Number(a, b)),
        (any::<usize>(), text_of(GARBAGE, 30)).prop_map(|(a, s)| Mutation::Garbage(a, s)),
        (
            any::<usize>(),
            proptest::collection::vec(any::<u8>(), 0..12)
        )
            .prop_map(|(a, b)| Mutation::Bytes(a, b)),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let n = lines.len().max(1);
    match m {
        // A text truncated to nothing has no line to delete or duplicate.
        Mutation::Delete(_) | Mutation::Duplicate(_) if lines.is_empty() => {}
        Mutation::Delete(k) => {
            lines.remove(k % n);
        }
        Mutation::Duplicate(k) => {
            let l = lines[k % n].clone();
            lines.insert(k % n, l);
        }
        Mutation::Truncate(k) => {
            let cut = k % text.len().max(1);
            let mut end = cut;
            while !text.is_char_boundary(end) {
                end -= 1;
            }
            return text[..end].to_string();
        }
        Mutation::Number(k, e) => {
            // Replace the value of a key = number line.
            let nums: Vec<usize> = (0..lines.len())
                .filter(|&i| {
                    lines[i].split_once('=').is_some_and(|(_, v)| {
                        v.trim()
                            .starts_with(|c: char| c.is_ascii_digit() || c == '-')
                    })
                })
                .collect();
            if !nums.is_empty() {
                let i = nums[k % nums.len()];
                let key = lines[i].split_once('=').unwrap().0.to_string();
                lines[i] = format!("{key}= {}", EXTREMES[*e]);
            }
        }
        Mutation::Garbage(k, s) => lines.insert(k % n, s.clone()),
        Mutation::Bytes(k, b) => lines.insert(k % n, String::from_utf8_lossy(b).to_string()),
    }
    lines.join("\n")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn mutated_presets_never_panic(scene in 0..SCENES.len(), muts in proptest::collection::vec(mutation(), 1..4)) {
        let mut text = presets::find(SCENES[scene]).unwrap().text.to_string();
        for m in &muts {
            text = apply(&text, m);
        }
        // Keep fills small: a mill mutated to a huge fill is refused quickly, not filled.
        check(text)?;
    }

    #[test]
    fn random_text_never_panics(text in text_of(TOML_ISH, 200)) {
        check(text)?;
    }
}

/// The mutations themselves never fail: an emptied text takes every mutation.
#[test]
fn an_empty_text_takes_every_mutation() {
    for m in [
        Mutation::Delete(3),
        Mutation::Duplicate(3),
        Mutation::Truncate(3),
        Mutation::Number(3, 0),
        Mutation::Garbage(3, "x = ".into()),
    ] {
        let out = apply("", &m);
        assert!(out.len() <= 4, "{m:?}: {out:?}");
    }
    // The case that once panicked: a preset truncated to nothing, then two deletions.
    let mut text = presets::find(SCENES[1]).unwrap().text.to_string();
    for m in [
        Mutation::Truncate(2478249109664113716),
        Mutation::Delete(0),
        Mutation::Delete(0),
    ] {
        text = apply(&text, &m);
    }
    check(text).unwrap();
}
