"""The one-line figure layout every benchmark script prints (name, seconds, per-sample figure,
target and ratio), shared so that bench.py can import its sections without an import circle."""


def row(name, seconds, n_samples, target_us=None, target_s=None, unit="us/sample"):
    per = seconds / n_samples * 1e6 if n_samples else float("nan")
    if target_us is not None:
        ratio = per / target_us
        print(f"{name:<58s} {seconds:9.3f} s  {per:9.3f} {unit:<10s} target {target_us:g} {unit}  ratio {ratio:5.2f}")
    elif target_s is not None:
        print(f"{name:<58s} {seconds:9.3f} s  {'':9s} {'':10s} target {target_s:g} s  ratio {seconds / target_s:5.2f}")
    else:
        print(f"{name:<58s} {seconds:9.3f} s  {per:9.3f} {unit}")
