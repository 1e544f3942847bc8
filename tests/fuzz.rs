//! Fuzzing on stable Rust (cargo-fuzz needs nightly): proptest drives mutated scenario files,
//! mutated URDFs and arbitrary bytes as every shared-memory payload through the parser, the
//! validators and the URDF loader. Each must answer Ok or a clear error, never panic or hang.
//! `SMSNAV_FUZZ_CASES` sets the cases per target (default 200 here; `scripts/fuzz.sh` runs
//! many more within a time bound and reports executions and findings).

use proptest::prelude::*;
use std::path::PathBuf;

fn cases() -> u32 {
    std::env::var("SMSNAV_FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200)
}

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// One edit of a text: what a typo, a bad tool or a truncated copy does to a file.
#[derive(Debug, Clone)]
enum Edit {
    DeleteLine(usize),
    DuplicateLine(usize),
    ReplaceNumber(usize, String),
    Truncate(usize),
    Insert(usize, String),
}

fn edit() -> impl Strategy<Value = Edit> {
    let number = prop_oneof![
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("-1".to_string()),
        Just("0".to_string()),
        Just("1e308".to_string()),
        Just("-1e-320".to_string()),
        Just("18446744073709551615".to_string()),
        Just("\"text\"".to_string()),
        Just("[]".to_string()),
        any::<f64>().prop_map(|x| format!("{x:e}")),
        any::<i64>().prop_map(|x| x.to_string()),
    ];
    prop_oneof![
        any::<usize>().prop_map(Edit::DeleteLine),
        any::<usize>().prop_map(Edit::DuplicateLine),
        (any::<usize>(), number).prop_map(|(k, v)| Edit::ReplaceNumber(k, v)),
        any::<usize>().prop_map(Edit::Truncate),
        (any::<usize>(), "[ -~\n]{0,40}").prop_map(|(k, v)| Edit::Insert(k, v)),
    ]
}

fn apply(text: &str, edits: &[Edit]) -> String {
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    for e in edits {
        if lines.is_empty() {
            break;
        }
        let n = lines.len();
        match e {
            Edit::DeleteLine(k) => {
                lines.remove(k % n);
            }
            Edit::DuplicateLine(k) => {
                let l = lines[k % n].clone();
                lines.insert(k % n, l);
            }
            Edit::ReplaceNumber(k, v) => {
                // the value after the first '=' of some line that has one
                if let Some(i) = (0..n)
                    .map(|j| (k + j) % n)
                    .find(|&i| lines[i].contains('='))
                {
                    let key = lines[i].split('=').next().unwrap_or_default().to_string();
                    lines[i] = format!("{key}= {v}");
                }
            }
            Edit::Truncate(k) => {
                let l = &mut lines[k % n];
                let cut = (k / n) % (l.len() + 1);
                let cut = (0..=cut)
                    .rev()
                    .find(|c| l.is_char_boundary(*c))
                    .unwrap_or(0);
                l.truncate(cut);
            }
            Edit::Insert(k, v) => lines.insert(k % (n + 1), v.clone()),
        }
    }
    lines.join("\n")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: cases(), failure_persistence: None, ..ProptestConfig::default() })]

    /// Mutated scenarios: parsed and validated, or refused with a message that names something.
    #[test]
    fn the_scenario_parser_and_validator_never_panic(edits in prop::collection::vec(edit(), 1..6)) {
        let path = repo().join("configs/default.toml");
        let text = apply(&std::fs::read_to_string(&path).unwrap(), &edits);
        match smsnav_config::Scenario::from_toml(&text, &path) {
            Ok(_) => {}
            Err(e) => prop_assert!(!e.to_string().trim().is_empty()),
        }
    }

    /// Mutated URDFs: a model, or an error.
    #[test]
    fn the_urdf_loader_never_panics(edits in prop::collection::vec(edit(), 1..6)) {
        let text = apply(
            &std::fs::read_to_string(repo().join("configs/robots/chaser.urdf")).unwrap(),
            &edits,
        );
        for base in [smsnav_multibody::BaseKind::Floating, smsnav_multibody::BaseKind::Fixed] {
            if let Err(e) = smsnav_multibody::Model::from_urdf_str(&text, base) {
                prop_assert!(!e.to_string().trim().is_empty());
            }
        }
    }

    /// Arbitrary bytes as every payload a consumer validates: accepted or refused, no panic.
    #[test]
    fn every_sample_validator_takes_arbitrary_bytes(bytes in prop::collection::vec(any::<u8>(), 8192)) {
        use smsnav_msgs::validate::{validate_feature_frame, validate_innovations};
        use smsnav_msgs::*;
        fn from_bytes<T: Default + Copy>(bytes: &[u8]) -> T {
            let mut v = T::default();
            let n = size_of::<T>().min(bytes.len());
            // SAFETY: every payload is #[repr(C)], Copy, made of integers and floats with
            // explicit padding fields (layouts asserted in msgs), so any bit pattern is a value
            // of the type; the validator decides whether it is a valid sample.
            unsafe {
                std::ptr::copy_nonoverlapping(bytes.as_ptr(), (&mut v as *mut T).cast::<u8>(), n);
            }
            v
        }
        fn check<T: Validate + Default + Copy>(bytes: &[u8]) {
            let _ = from_bytes::<T>(bytes).validate();
        }
        check::<TruthState>(&bytes);
        check::<Commands>(&bytes);
        check::<JointReadings>(&bytes);
        check::<Estimate>(&bytes);
        check::<EstimatorCheckpoint>(&bytes);
        check::<Health>(&bytes);
        // slice samples: a header and as many items as the bytes give, whatever it declares
        let fh: FeatureFrameHeader = from_bytes(&bytes);
        let feats: Vec<Feature> = bytes[64..]
            .chunks_exact(size_of::<Feature>())
            .take(bytes[0] as usize % (MAX_FEATURES + 2))
            .map(from_bytes::<Feature>)
            .collect();
        let _ = validate_feature_frame(&fh, &feats);
        for f in &feats {
            let _ = f.check();
        }
        let ih: InnovationHeader = from_bytes(&bytes[8..]);
        let items: Vec<Innovation> = bytes[64..]
            .chunks_exact(size_of::<Innovation>())
            .take(bytes[1] as usize % (MAX_INNOVATIONS + 2))
            .map(from_bytes::<Innovation>)
            .collect();
        let _ = validate_innovations(&ih, &items);
    }
}
