#!/usr/bin/env python3
"""Writes models/tests/fixtures/sklearn_gp.json: scikit-learn GaussianProcessRegressor predictions with fixed
hyperparameters, the oracle for models/tests/gp_sklearn.rs (the test itself needs no Python).

Kernel = ConstantKernel(sf2) * RBF(l, ARD) + WhiteKernel(sn2), alpha=0, optimizer=None, normalize_y=False.
The latent variance is diag(predict(..., return_cov=True)) - sn2 (the WhiteKernel adds sn2 on the diagonal).
For the hinge case sklearn fits y - m(x) and m(x) is added back (sklearn has no mean functions).
Also records sklearn's log marginal likelihood and its gradient w.r.t. log hyperparameters.

Run: python3 models/scripts/make_sklearn_fixture.py   (numpy, scikit-learn; versions are recorded in the file)
"""
import json
import pathlib

import numpy as np
import sklearn
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel


def hinge(x, input_, side, c1, c2, c3):
    s = 1.0 if side == "above" else -1.0
    return c1 + c2 * np.maximum(0.0, s * (x[:, input_] - c3))


def case(name, rng, d, m, q, ls, sf2, sn2, mean):
    x = rng.uniform(-0.2, 0.2, size=(m, d))
    xq = rng.uniform(-0.25, 0.25, size=(q, d))
    y = 3.0 * np.sin(8.0 * x[:, 0]) + 2.0 * x[:, -1] + rng.normal(0.0, 0.5, size=m)
    mx = np.zeros(m)
    mq = np.zeros(q)
    if mean["kind"] == "hinge":
        args = (mean["input"], mean["side"], mean["c1"], mean["c2"], mean["c3"])
        mx = hinge(x, *args)
        mq = hinge(xq, *args)
        y = y + mx
    fixed = ConstantKernel(sf2, "fixed") * RBF(np.array(ls), "fixed") + WhiteKernel(sn2, "fixed")
    gpr = GaussianProcessRegressor(kernel=fixed, alpha=0.0, optimizer=None, normalize_y=False)
    gpr.fit(x, y - mx)
    mu, cov = gpr.predict(xq, return_cov=True)
    # Same kernel with free bounds, only to get the likelihood gradient w.r.t. the log hyperparameters.
    free = ConstantKernel(sf2, (1e-9, 1e9)) * RBF(np.array(ls), (1e-9, 1e9)) + WhiteKernel(sn2, (1e-9, 1e9))
    gpr2 = GaussianProcessRegressor(kernel=free, alpha=0.0, optimizer=None, normalize_y=False).fit(x, y - mx)
    lml, grad = gpr2.log_marginal_likelihood(gpr2.kernel_.theta, eval_gradient=True)
    # sklearn's theta order: [log sf2, log l_1..l_d, log sn2]; ours: [log l_1..l_d, log sf2, log sn2].
    grad_ours = list(-grad[1 : 1 + d]) + [-grad[0], -grad[1 + d]]
    return {
        "name": name,
        "input_dim": d,
        "inputs": x.tolist(),
        "targets": y.tolist(),
        "hyperparameters": {"length_scales": ls, "signal_variance": sf2, "noise_variance": sn2},
        "mean": mean,
        "queries": xq.tolist(),
        "mean_expected": (mu + mq).tolist(),
        "latent_variance_expected": (np.diag(cov) - sn2).tolist(),
        "nll_expected": -float(lml),
        "nll_grad_log_kernel_expected": [float(g) for g in grad_ours],
    }


def main():
    rng = np.random.default_rng(20230415)
    cases = [
        case("zero_mean_3d", rng, 3, 30, 25, [0.1, 0.2, 0.05], 1.7, 0.3, {"kind": "zero"}),
        case(
            "hinge_3d",
            rng,
            3,
            40,
            25,
            [0.12, 0.08, 0.15],
            1.1,
            12.5,
            {"kind": "hinge", "input": 2, "side": "below", "c1": -2.0, "c2": 30000.0, "c3": -0.05},
        ),
        case("zero_mean_6d", rng, 6, 50, 20, [0.1, 0.15, 0.2, 0.3, 0.25, 0.4], 2.5, 0.8, {"kind": "zero"}),
    ]
    out = {
        "generator": "models/scripts/make_sklearn_fixture.py",
        "sklearn_version": sklearn.__version__,
        "numpy_version": np.__version__,
        "cases": cases,
    }
    path = pathlib.Path(__file__).resolve().parent.parent / "tests" / "fixtures" / "sklearn_gp.json"
    path.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
