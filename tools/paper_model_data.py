"""Write the paper's own flat-quadruped data into the package (run by hand, once).

Usage::

    python tools/paper_model_data.py "Flat Quadruped H infinity.ipynb"

The notebook is the authors' (GitHub ``Ahmad0Aldaher/Flat_Quadruped_H_infinity``,
``Flat Quadruped H infinity.ipynb``). Its printed cell outputs hold the nominal model
(``An`` = A_r, ``Ar`` = A_rho, ``Bn`` = B, the constraint Jacobian ``J``) and the results
of its observer-based design. This script reads them from the printed text, adds the
magnitudes of Appendix A's uncertainty blocks (typed from the paper, signs lost) and
the notebook's coordinate basis ``E = [N, R]`` (see ``docs/observer.md``, "The
notebook's basis"), and writes

* ``src/hinfwalk/data/flat_quadruped_paper.json`` (the model), and
* ``src/hinfwalk/data/authors_observer_notebook.json`` (what the observer cells printed).

Nothing in the package runs this script; the JSON files are the data.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
from scipy.linalg import null_space, orth

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "src" / "hinfwalk" / "data"

#: Appendix A of the paper as printed (row by row of the printed matrix; "a e-k" is
#: a x 10^-k: the extracted text lost every minus sign, also those of the exponents).
APPENDIX = {
    "M1": ((6, 3), "1.04e-3 2.56e-4 7.12e-5 4.21e-4 8.17e-4 5.57e-5 4.98e-3 1.24e-3 2.07e-4 "
                   "4.60e-3 1.84e-4 3.41e-4 8.31e-3 1.01e-3 2.89e-4 7.54e-3 1.84e-3 1.95e-5"),
    "N1": ((3, 6), "0.10 0.94 0.23 0.06 0.10 0.21 0.97 0.04 0.22 0.05 0.07 0.09 "
                   "0.13 0.06 0.49 0.60 0.41 0.46"),
    "M2": ((6, 2), "1.11e-5 9.13e-6 5.18e-5 1.16e-5 1.25e-4 3.98e-5 1.57e-8 5.07e-5 "
                   "2.46e-4 2.22e-5 3.40e-6 3.33e-7"),
    "N2": ((2, 4), "0.52 0.07 0.85 0.09 0.15 0.17 0.20 0.95"),
    "M3": ((6, 3), "1.16e-3 2.34e-4 8.71e-5 1.54e-3 2.49e-3 1.27e-4 8.16e-3 1.45e-3 2.80e-4 "
                   "5.74e-3 6.09e-3 2.49e-4 1.29e-2 6.73e-3 1.59e-4 8.01e-3 8.35e-3 2.21e-4"),
    # printed as N3^T (8 x 3)
    "N3T": ((8, 3), "2.31e-3 8.96e-3 0.18 0.70 0.08 0.49 1.42e-2 0.04 0.68 3.61e-3 4.07e-3 "
                    "0.02 6.26e-3 0.99 0.10 6.65e-4 1.00e-3 0.01 0.71 0.07 0.50 4.39e-3 "
                    "1.46e-3 0.08"),
}
#: Appendix A's nominal matrices as printed (two digits; A_rho printed transposed).
APPENDIX_NOMINAL = {
    "A_r": ((6, 6), "1.98 1.44 0.81 0.35 0.25 1.45 3.57 3.35 0.69 0.51 1.64 1.26 6.26 7.70 "
                    "4.31 0.06 2.58 1.23 2.13 6.26 3.78 1.56 0.40 0.63 0.01 0.54 0.11 1.70 "
                    "2.05 0.49 8.38 3.94 0.68 0.88 1.39 3.79"),
    "A_rhoT": ((8, 6), "5.87e-6 1.57e-5 7.19e-5 5.37e-5 9.16e-5 5.51e-5 2.13 3.75 9.91 9.05 "
                       "1.69 3.40 0.18 0.48 0.54 0.36 0.41 1.39 2.40e-8 6.68e-8 5.89e-7 "
                       "7.34e-7 3.82e-7 6.71e-7 1.38 2.05 3.26 1.66 2.32 5.52 5.64e-6 2.02e-5 "
                       "9.21e-5 7.35e-5 1.05e-4 6.76e-5 2.44 3.95 11.46 11.84 3.07 2.31 "
                       "7.14e-6 1.10e-5 6.05e-5 4.79e-5 8.43e-5 5.90e-5"),
    "B": ((6, 4), "0.13 0.08 0.03 0.44 0.67 0.02 0.48 0.81 1.49 0.45 1.39 0.68 0.47 0.51 "
                  "0.61 0.70 1.37 0.59 1.78 0.20 0.66 0.71 0.21 2.96"),
}

#: The notebook's row-space basis is scipy's ``orth(G^T)`` with the two columns of
#: each of the first three pairs of equal singular values swapped (G = blkdiag(J, J)
#: has every singular value twice, so LAPACK may return either order): the order that
#: makes the printed observer gains give the printed closed-loop eigenvalues.
R_ORDER = (1, 0, 3, 2, 5, 4, 6, 7)


def _matrix(shape, text):
    return np.array([float(v) for v in text.split()]).reshape(shape)


def _printed(text: str, name: str, end: str | None) -> np.ndarray:
    start = text.index(name + ":") + len(name) + 1
    stop = text.index(end, start) if end else len(text)
    rows = re.findall(r"\[([^\[\]]+)\]", text[start:stop])
    return np.array([[float(v) for v in r.split()] for r in rows])


def _eigs(text: str) -> list[list[float]]:
    body = text[text.index("[") + 1 : text.index("]")].replace(" ", "")
    vals = re.findall(r"[-+]?\d+\.\d*(?:e[-+]?\d+)?[-+]\d+\.\d*(?:e[-+]?\d+)?j", body)
    return [[complex(v).real, complex(v).imag] for v in vals]


def main(path: str) -> None:
    nb = json.loads(Path(path).read_text())
    out = lambda i: "".join("".join(o.get("text", "")) for o in nb["cells"][i]["outputs"])  # noqa: E731
    t13 = out(13)
    J = _printed(t13, "J", "dJ:")
    A_r = _printed(t13, "An", "Ar:")
    A_rho = _printed(t13, "Ar", "Bn:")
    B = _printed(t13, "Bn", None)
    G = np.block([[J, np.zeros((4, 7))], [np.zeros((4, 7)), J]])
    N = null_space(G)
    R = orth(G.T)[:, list(R_ORDER)]
    unc = {k: _matrix(*v).tolist() for k, v in APPENDIX.items() if k != "N3T"}
    unc["N3"] = _matrix(*APPENDIX["N3T"]).T.tolist()
    nominal = {k: _matrix(*v) for k, v in APPENDIX_NOMINAL.items()}
    model = {
        "A_r": A_r.tolist(), "A_rho": A_rho.tolist(), "B": B.tolist(),
        "J": J.tolist(), "E_N": N.tolist(), "E_R": R.tolist(),
        "uncertainty_magnitudes": unc,
        "appendix_nominal": {"A_r": nominal["A_r"].tolist(),
                             "A_rho": nominal["A_rhoT"].T.tolist(),
                             "B": nominal["B"].tolist()},
    }
    (DATA / "flat_quadruped_paper.json").write_text(json.dumps(model, indent=1) + "\n")
    t28, t50 = out(28), out(50)
    grid = re.findall(r"gamma:\s+(\S+)\nepsilon:\s+(\S+)", out(47))
    obs = {
        "feasibility": {"eps": 0.06, "K_r": _printed(t28, "K_r", "L:").tolist(),
                        "L": _printed(t28, "L", None).tolist(), "eigenvalues": _eigs(out(29)),
                        "n_variables": 396},
        "best": {"eps": 0.06845019317659706, "gamma": 0.06245988188989365,
                 "K_r": _printed(t50, "K_r", "L:").tolist(),
                 "L": _printed(t50, "L", None).tolist(), "eigenvalues": _eigs(out(51)),
                 "n_variables": 397, "solver": "MOSEK"},
        "grid": [[float(e), float(g)] for g, e in grid],
        "simulated_l2_gain": 0.021670851781872218,
        "l": 10,
    }
    (DATA / "authors_observer_notebook.json").write_text(json.dumps(obs, indent=1) + "\n")
    # scipy's basis depends on the machine's LAPACK: check that the one written is the
    # notebook's (its printed gains give its printed eigenvalues)
    sys.path.insert(0, str(ROOT / "src"))
    from hinfwalk.design.observer_authors import _record, basis_residual
    from hinfwalk.model.paper import _load

    _load.cache_clear()
    _record.cache_clear()
    res = basis_residual(N, R)
    if res > 1e-5:
        raise SystemExit(f"this machine's null_space / orth give another basis (residual "
                         f"{res:.3g}): reorder R's pairs (R_ORDER) or N until it is ~1e-7")
    print(f"basis residual {res:.2e}: the notebook's basis")


if __name__ == "__main__":
    main(sys.argv[1])
