"""Our chain + HTD + LDA on ContractionIntensity S1-S3, both protocols of the dataset README,
beside LibEMG 2.0.3's published window accuracies (a check of the feature conventions).

Run: ``.venv/bin/python benchmarks/signal_vs_libemg.py [DATASET_DIR]``
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

from myoreach.signal import PreprocessConfig, extract_signal_features, preprocess

LIBEMG = {1: (0.933, 0.673), 2: (0.792, 0.655), 3: (0.907, 0.782)}
PERCENT_LEVELS = ["20P", "30P", "40P", "50P", "60P", "70P", "80P"]


def subject_accuracies(path: Path) -> tuple[float, float]:
    z = dict(np.load(path))
    cfg = PreprocessConfig(fs=float(z["fs"]), notch_hz=60.0)
    feats, labels, reps, levels = [], [], [], []
    for i in range(len(z["files"])):
        trial = z["emg"][z["start"][i] : z["stop"][i]]
        f = extract_signal_features(preprocess(trial, cfg).filtered, "HTD", 200, 50)
        feats.append(f)
        labels.append(np.full(len(f), z["cls"][i]))
        reps.append(np.full(len(f), z["rep"][i]))
        levels.append(np.full(len(f), z["level"][i]))
    x, y, rep, lv = (np.concatenate(a) for a in (feats, labels, reps, levels))
    pct = np.isin(lv, PERCENT_LEVELS)
    within = (
        LinearDiscriminantAnalysis()
        .fit(x[pct & (rep <= 2)], y[pct & (rep <= 2)])
        .score(x[pct & (rep >= 3)], y[pct & (rep >= 3)])
    )
    train, test = lv == "50P", (lv != "50P") & (lv != "MVC")
    level50 = LinearDiscriminantAnalysis().fit(x[train], y[train]).score(x[test], y[test])
    return float(within), float(level50)


def main() -> None:
    root = (
        Path(sys.argv[1]) if len(sys.argv) > 1 else Path("../shared/datasets/contraction_intensity")
    )
    print(f"{'subject':8} {'within':>8} {'LibEMG':>8} {'level50':>8} {'LibEMG':>8}")
    ours = []
    for s, (ref_w, ref_l) in LIBEMG.items():
        w, lev = subject_accuracies(root / f"S{s}.npz")
        ours.append((w, lev))
        print(f"S{s:<7} {w:8.3f} {ref_w:8.3f} {lev:8.3f} {ref_l:8.3f}")
    mw, ml = np.mean(ours, axis=0)
    rw, rl = np.mean(list(LIBEMG.values()), axis=0)
    print(f"{'mean':8} {mw:8.3f} {rw:8.3f} {ml:8.3f} {rl:8.3f}")


if __name__ == "__main__":
    main()
