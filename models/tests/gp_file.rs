//! The model file: save/load round trip, newer versions and inconsistent shapes refused.
#![allow(clippy::unwrap_used)] // Test helpers fail loudly on bad fixtures.

use comanip_models::{
    FitSettings, ForceModel, ForcePrediction, GpError, HingeSide, MeanSpec, ModelSet, SyntheticContact,
    fit_mode,
};

fn model_set() -> ModelSet {
    let mut s = FitSettings::new(3, 3);
    s.means[2] = MeanSpec::Hinge {
        input: 2,
        side: Some(HingeSide::Below),
    };
    s.starts = 1;
    let a = fit_mode(
        "press",
        &SyntheticContact::default().demonstrations().unwrap(),
        &s,
    )
    .unwrap();
    let demos = SyntheticContact {
        surface_z: -0.32,
        seed: 2,
        ..SyntheticContact::default()
    }
    .demonstrations()
    .unwrap();
    let b = fit_mode("press_high", &demos, &s).unwrap();
    ModelSet::new("base", "m", "N", vec![a, b]).unwrap()
}

#[test]
fn round_trip_gives_identical_predictions() {
    let set = model_set();
    let path = std::env::temp_dir().join(format!("comanip_gp_roundtrip_{}.json", std::process::id()));
    set.save(&path).unwrap();
    let back = ModelSet::load(&path).unwrap();
    std::fs::remove_file(&path).ok();
    assert_eq!(back.frame(), "base");
    assert_eq!(back.pose_units(), "m");
    assert_eq!(back.force_units(), "N");
    assert_eq!(back.modes().len(), 2);
    assert_eq!(back.modes()[1].name(), "press_high");
    assert!(back.mode("press").is_some());
    for (a, b) in set.modes().iter().zip(back.modes()) {
        for gp in 0..3 {
            assert_eq!(a.dims()[gp].hyperparameters(), b.dims()[gp].hyperparameters());
            assert_eq!(a.dims()[gp].mean_function(), b.dims()[gp].mean_function());
        }
        let mut pa = ForcePrediction::zeros(3, 3);
        let mut pb = ForcePrediction::zeros(3, 3);
        for i in 0..50 {
            let x = [
                0.44 + 0.002 * i as f64,
                -0.01 + 0.0005 * i as f64,
                -0.345 + 0.001 * i as f64,
            ];
            a.predict_into(&x, &mut pa);
            b.predict_into(&x, &mut pb);
            assert_eq!(pa, pb, "prediction differs after reload at {x:?}");
        }
    }
    assert_eq!(set.to_json().unwrap(), back.to_json().unwrap());
}

fn edit(text: &str, f: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v: serde_json::Value = serde_json::from_str(text).unwrap();
    f(&mut v);
    v.to_string()
}

#[test]
fn newer_version_and_bad_shapes_are_refused() {
    let text = model_set().to_json().unwrap();

    let newer = edit(&text, |v| {
        v["version"] = 2.into();
        v["something_new"] = 1.into();
    });
    let e = ModelSet::from_json(&newer).unwrap_err();
    assert!(
        matches!(
            e,
            GpError::NewerFormatVersion {
                found: 2,
                supported: 1
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("newer"), "{e}");

    let not_ours = edit(&text, |v| v["format"] = "something-else".into());
    assert!(matches!(
        ModelSet::from_json(&not_ours),
        Err(GpError::NotAModelFile { .. })
    ));

    let short_targets = edit(&text, |v| {
        v["modes"][1]["dims"][2]["targets"].as_array_mut().unwrap().pop();
    });
    let e = ModelSet::from_json(&short_targets).unwrap_err();
    assert!(
        matches!(
            e,
            GpError::ShapeMismatch {
                expected: 50,
                found: 49,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("modes[1].dims[2].targets"), "{e}");

    let short_row = edit(&text, |v| {
        v["modes"][0]["inputs"][7].as_array_mut().unwrap().pop();
    });
    let e = ModelSet::from_json(&short_row).unwrap_err();
    assert!(e.to_string().contains("modes[0].inputs[7]"), "{e}");

    let missing_dim = edit(&text, |v| {
        v["modes"][0]["dims"].as_array_mut().unwrap().pop();
    });
    assert!(
        ModelSet::from_json(&missing_dim)
            .unwrap_err()
            .to_string()
            .contains("modes[0].dims")
    );

    let bad_ls = edit(&text, |v| {
        v["modes"][0]["dims"][0]["hyperparameters"]["length_scales"]
            .as_array_mut()
            .unwrap()
            .pop();
    });
    let e = ModelSet::from_json(&bad_ls).unwrap_err();
    assert!(
        e.to_string()
            .contains("modes[0].dims[0].hyperparameters.length_scales"),
        "{e}"
    );

    let bad_noise = edit(&text, |v| {
        v["modes"][0]["dims"][1]["hyperparameters"]["noise_variance"] = (-1.0).into()
    });
    assert!(matches!(
        ModelSet::from_json(&bad_noise),
        Err(GpError::InvalidSetting { .. })
    ));

    let bad_hinge = edit(&text, |v| v["modes"][0]["dims"][2]["mean"]["input"] = 5.into());
    assert!(
        ModelSet::from_json(&bad_hinge)
            .unwrap_err()
            .to_string()
            .contains("mean.input")
    );

    let dup = edit(&text, |v| v["modes"][1]["name"] = "press".into());
    assert!(
        ModelSet::from_json(&dup)
            .unwrap_err()
            .to_string()
            .contains("modes[1].name")
    );

    assert!(matches!(ModelSet::from_json("{not json"), Err(GpError::Json(_))));
    assert!(matches!(
        ModelSet::load(std::path::Path::new("/nonexistent/models.json")),
        Err(GpError::Io { .. })
    ));
}

#[test]
fn a_reader_racing_a_writer_never_sees_half_a_file() {
    let set = model_set();
    let dir = std::env::temp_dir().join(format!("comanip_gp_race_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("models.json");
    set.save(&path).unwrap();
    let stop = std::sync::atomic::AtomicBool::new(false);
    let loads = std::thread::scope(|scope| {
        let writers: Vec<_> = (0..2)
            .map(|_| {
                scope.spawn(|| {
                    for _ in 0..50 {
                        set.save(&path).unwrap();
                    }
                })
            })
            .collect();
        let reader = scope.spawn(|| {
            // At least one load, however the threads are scheduled.
            let mut loads = 0;
            loop {
                ModelSet::load(&path).unwrap();
                loads += 1;
                if stop.load(std::sync::atomic::Ordering::Relaxed) {
                    break loads;
                }
            }
        });
        for w in writers {
            w.join().unwrap();
        }
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        reader.join().unwrap()
    });
    assert!(loads > 0);
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(
        left,
        vec![std::ffi::OsString::from("models.json")],
        "temporary files left behind"
    );
}
