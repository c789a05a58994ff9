#!/usr/bin/env python3
"""Side-by-side benchmark: keygrasp's Rust mixtures (task_model::gmm) against scikit-learn.

Fits scikit-learn's BayesianGaussianMixture (Dirichlet process, full covariances) and
GaussianMixture (EM, full covariances) on the same train sets, with the same settings, as
`examples/gmm_fit.rs`, and prints both fit times, both held-out mean log-likelihoods and
the ratios.

    python3 bench/gmm_vs_sklearn.py [--data ENCODED.json] [--runs 5]

--data takes the dataset format `keygrasp train --export-encoded FILE.json` writes:
{"datasets": [{"name": ..., "train": [[...]], "test": [[...]]}]}. Without it the script
generates a synthetic dataset of that shape (and says so).

Held-out log-likelihood of the DP fit is reported two ways for scikit-learn:
  * "density": mean ln sum_k w_k N(x | m_k, C_k) with scikit-learn's weights_, means_,
    covariances_, the same predictive density our Gmm exposes (apples to apples);
  * "score()": scikit-learn's own BayesianGaussianMixture.score(), an expectation under the
    variational posterior that is not a normalised density (it lies below the first).
The pass criterion compares densities.

Python is used only here, never at run time. The script makes its own venv in /tmp.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

VENV = "/tmp/kg-bench-venv"
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def ensure_venv():
    """Re-run this script inside a venv that has numpy, scipy and scikit-learn."""
    venv_python = os.path.join(VENV, "bin", "python")
    if os.path.realpath(sys.prefix) == os.path.realpath(VENV):
        try:
            import numpy  # noqa: F401
            import scipy  # noqa: F401
            import sklearn  # noqa: F401
            return
        except ImportError:
            pass
    if not os.path.exists(venv_python):
        subprocess.check_call([sys.executable, "-m", "venv", VENV])
    subprocess.check_call([venv_python, "-m", "pip", "install", "-q", "numpy", "scipy", "scikit-learn"])
    os.execv(venv_python, [venv_python, os.path.abspath(__file__)] + sys.argv[1:])


def synthetic_datasets(seed):
    """Mixtures of 3 anisotropic Gaussians in 3-5 D, the shape of encoded exemplar data."""
    import numpy as np

    rng = np.random.default_rng(seed)
    sets = []
    for dim, n_train, n_test in [(3, 200, 400), (4, 300, 600), (4, 600, 600), (5, 400, 600)]:
        weights = np.array([0.5, 0.3, 0.2])
        means = rng.normal(0.0, 1.0, size=(3, dim))
        covs = []
        for _ in range(3):
            a = rng.normal(0.0, 0.25, size=(dim, dim))
            covs.append(a @ a.T + 0.02 * np.eye(dim))

        def draw(n):
            labels = rng.choice(3, size=n, p=weights)
            return np.array([rng.multivariate_normal(means[k], covs[k]) for k in labels])

        sets.append({"name": f"synthetic-{dim}d-{n_train}", "train": draw(n_train).tolist(), "test": draw(n_test).tolist()})
    return {"datasets": sets}


def mixture_log_density(x, weights, means, covariances):
    import numpy as np
    from scipy.special import logsumexp
    from scipy.stats import multivariate_normal

    terms = [np.log(w) + multivariate_normal(m, c).logpdf(x) for w, m, c in zip(weights, means, covariances) if w > 0]
    return float(np.mean(logsumexp(np.vstack(terms), axis=0)))


def sklearn_fits(ds, args):
    import warnings

    import numpy as np
    from sklearn.exceptions import ConvergenceWarning
    from sklearn.mixture import BayesianGaussianMixture, GaussianMixture

    train = np.asarray(ds["train"], dtype=float)
    test = np.asarray(ds["test"], dtype=float)
    out = {}
    makers = {
        "em": lambda seed: GaussianMixture(
            n_components=args.em_components, covariance_type="full", tol=args.tol, reg_covar=args.reg_covar,
            max_iter=args.em_max_iter, n_init=args.em_n_init, init_params="kmeans", random_state=seed),
        "dp": lambda seed: BayesianGaussianMixture(
            n_components=args.dp_components, covariance_type="full",
            weight_concentration_prior_type="dirichlet_process", tol=args.tol, reg_covar=args.reg_covar,
            max_iter=args.dp_max_iter, init_params="kmeans", random_state=seed),
    }
    for method, make in makers.items():
        times, density, score, comps, iters, converged = [], [], [], [], [], 0
        for r in range(args.runs):
            model = make(args.seed + r)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ConvergenceWarning)
                start = time.perf_counter()
                model.fit(train)
                times.append((time.perf_counter() - start) * 1e3)
            density.append(mixture_log_density(test, model.weights_, model.means_, model.covariances_))
            score.append(float(model.score(test)))
            comps.append(int(np.sum(model.weights_ > args.prune_weight)))
            iters.append(model.n_iter_)
            converged += int(model.converged_)
        out[method] = {
            "fit_ms_median": statistics.median(times),
            "test_density_ll": statistics.mean(density),
            "test_score": statistics.mean(score),
            "mean_components_above_prune": statistics.mean(comps),
            "mean_iterations": statistics.mean(iters),
            "converged_runs": converged,
        }
    return out


def run_rust(data_path, args):
    build = ["cargo", "build", "--release", "--quiet", "--example", "gmm_fit"]
    subprocess.check_call(build, cwd=REPO)
    exe = os.path.join(REPO, "target", "release", "examples", "gmm_fit")
    cmd = [exe, data_path, "--runs", str(args.runs), "--seed", str(args.seed),
           "--em-components", str(args.em_components), "--em-n-init", str(args.em_n_init),
           "--em-max-iter", str(args.em_max_iter), "--dp-components", str(args.dp_components),
           "--dp-max-iter", str(args.dp_max_iter), "--tol", str(args.tol), "--reg-covar", str(args.reg_covar),
           "--prune-weight", str(args.prune_weight)]
    return json.loads(subprocess.check_output(cmd, cwd=REPO))


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--data", help="dataset JSON (default: generate a synthetic one)")
    parser.add_argument("--runs", type=int, default=5, help="fits per dataset and method (seeds seed..seed+runs-1)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--em-components", type=int, default=3)
    parser.add_argument("--em-n-init", type=int, default=1)
    parser.add_argument("--em-max-iter", type=int, default=100)
    parser.add_argument("--dp-components", type=int, default=10)
    parser.add_argument("--dp-max-iter", type=int, default=500)
    parser.add_argument("--tol", type=float, default=1e-3)
    parser.add_argument("--reg-covar", type=float, default=1e-6)
    parser.add_argument("--prune-weight", type=float, default=0.01)
    parser.add_argument("--json", action="store_true", help="also print the full results as JSON")
    args = parser.parse_args()
    ensure_venv()

    if args.data:
        data_path = os.path.abspath(args.data)
        with open(data_path) as f:
            data = json.load(f)
        print(f"dataset: {data_path}")
    else:
        data = synthetic_datasets(args.seed)
        fd, data_path = tempfile.mkstemp(prefix="kg-gmm-", suffix=".json")
        with os.fdopen(fd, "w") as f:
            json.dump(data, f)
        print("dataset: SYNTHETIC (no --data given; 3-component mixtures in 3-5 D, the shape of the encoded "
              "exemplar data; pass --data from `keygrasp train --export-encoded` for the real thing)")

    rust = {d["name"]: d for d in run_rust(data_path, args)["datasets"]}
    results = []
    header = (f"{'dataset':<24} {'method':<4} {'n':>5} {'d':>2} {'sk ms':>9} {'ours ms':>9} {'speedup':>8} "
              f"{'sk LL':>9} {'ours LL':>9} {'LL diff %':>9} {'sk score()':>10} {'sk K':>5} {'our K':>5}")
    print(header)
    print("-" * len(header))
    worst_speedup, worst_ll = float("inf"), float("inf")
    for ds in data["datasets"]:
        sk = sklearn_fits(ds, args)
        ours = rust[ds["name"]]
        for method in ("em", "dp"):
            s, o = sk[method], ours[method]
            speedup = s["fit_ms_median"] / o["fit_ms_median"]
            sk_ll, our_ll = s["test_density_ll"], o["test_mean_log_likelihood"]
            diff_pct = 100.0 * (our_ll - sk_ll) / abs(sk_ll)
            worst_speedup = min(worst_speedup, speedup)
            worst_ll = min(worst_ll, diff_pct)
            print(f"{ds['name']:<24} {method:<4} {len(ds['train']):>5} {len(ds['train'][0]):>2} "
                  f"{s['fit_ms_median']:>9.2f} {o['fit_ms_median']:>9.3f} {speedup:>7.1f}x "
                  f"{sk_ll:>9.4f} {our_ll:>9.4f} {diff_pct:>+9.2f} {s['test_score']:>10.4f} "
                  f"{s['mean_components_above_prune']:>5.1f} {o['mean_components']:>5.1f}")
            results.append({"dataset": ds["name"], "method": method, "sklearn": s, "ours": o,
                            "speedup": speedup, "test_ll_diff_pct": diff_pct})
    print()
    print(f"slowest speedup: {worst_speedup:.1f}x (goal >= 10x): {'PASS' if worst_speedup >= 10 else 'FAIL'}")
    print(f"worst held-out log-likelihood difference: {worst_ll:+.2f} % of |sklearn| (goal >= -2 %): "
          f"{'PASS' if worst_ll >= -2.0 else 'FAIL'}")
    if args.json:
        print(json.dumps(results, indent=2))


if __name__ == "__main__":
    main()
