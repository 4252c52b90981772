//! GP predictions (eq. 2) and likelihood against scikit-learn's GaussianProcessRegressor with fixed
//! hyperparameters. The fixture is made by `models/scripts/make_sklearn_fixture.py`; no Python needed here.
#![allow(clippy::unwrap_used)] // Test helpers fail loudly on bad fixtures.

use comanip_models::{
    ForceModel, ForcePrediction, GpForceModel, Hyperparameters, MeanFunction, NllData, ScalarGp,
    negative_log_likelihood,
};
use serde_json::Value;

const FIXTURE: &str = include_str!("fixtures/sklearn_gp.json");

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}
fn vals(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}
fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * b.abs().max(1.0)
}

#[test]
fn predictions_match_sklearn_to_1e9() {
    let fixture: Value = serde_json::from_str(FIXTURE).unwrap();
    let cases = fixture["cases"].as_array().unwrap();
    assert_eq!(cases.len(), 3);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let d = case["input_dim"].as_u64().unwrap() as usize;
        let inputs: Vec<f64> = rows(&case["inputs"]).concat();
        let targets = vals(&case["targets"]);
        let hyper: Hyperparameters = serde_json::from_value(case["hyperparameters"].clone()).unwrap();
        let mean: MeanFunction = serde_json::from_value(case["mean"].clone()).unwrap();
        let gp = ScalarGp::new(d, inputs.clone(), targets.clone(), hyper.clone(), mean).unwrap();
        let model = GpForceModel::new(name, vec![gp]).unwrap();
        let queries = rows(&case["queries"]);
        let mu = vals(&case["mean_expected"]);
        let var = vals(&case["latent_variance_expected"]);
        let mut out = ForcePrediction::zeros(d, 1);
        let mut worst = (0.0f64, 0.0f64);
        for (q, (m_ref, v_ref)) in queries.iter().zip(mu.iter().zip(&var)) {
            model.predict_into(q, &mut out);
            worst.0 = worst.0.max((out.mean[0] - m_ref).abs() / m_ref.abs().max(1.0));
            worst.1 = worst
                .1
                .max((out.variance[0] - v_ref).abs() / v_ref.abs().max(1.0));
            assert!(
                close(out.mean[0], *m_ref, 1e-9),
                "{name}: mean {} vs sklearn {m_ref} at {q:?}",
                out.mean[0]
            );
            assert!(
                close(out.variance[0], *v_ref, 1e-9),
                "{name}: variance {} vs sklearn {v_ref} at {q:?}",
                out.variance[0]
            );
        }
        eprintln!(
            "{name}: worst relative error mean {:.2e}, variance {:.2e}",
            worst.0, worst.1
        );

        // The likelihood and its gradient w.r.t. the log kernel hyperparameters.
        let data = NllData::new(d, inputs, targets).unwrap();
        let mut theta: Vec<f64> = hyper.length_scales.iter().map(|l| l.ln()).collect();
        theta.push(hyper.signal_variance.ln());
        theta.push(hyper.noise_variance.ln());
        let v = negative_log_likelihood(&data, &theta, &mean).unwrap();
        let nll_ref = case["nll_expected"].as_f64().unwrap();
        assert!(
            close(v.nll, nll_ref, 1e-9),
            "{name}: nll {} vs sklearn {nll_ref}",
            v.nll
        );
        let g_ref = vals(&case["nll_grad_log_kernel_expected"]);
        for (i, g) in g_ref.iter().enumerate() {
            assert!(
                close(v.grad[i], *g, 1e-8),
                "{name}: dNLL/dtheta[{i}] {} vs sklearn {g}",
                v.grad[i]
            );
        }
    }
}
