"""Print the measured size figures of the zoo's models and Gideon variants (a markdown table).

    python benchmarks/zoo_figures.py

Each row exports the model in memory (nothing written) and reports what
gideon_deploy.zoo.stats measures: parameters, int8 weight bytes (int8 conv
weights + int32 biases, KB = 1024 B), conv MACs, the largest activation and the
peak live int8 bytes in ONNX node order.
"""
from __future__ import annotations

from gideon_deploy import zoo

ROWS = [
    ("gideon", {}),
    ("gideon", {"norm": "batchnorm"}),
    ("gideon", {"act": "pwl"}),
    ("gideon", {"norm": "batchnorm", "act": "pwl"}),
    ("gideon", {"desc_dim": 8}),
    ("gideon", {"desc_dim": 16}),
    ("gideon", {"desc_dim": 256}),
    ("gideon", {"desc_dim": 512}),
    ("gideon", {"blocks": "inception,residual,bottleneck,conv"}),
    ("superpoint", {}),
]


def main() -> None:
    print("| model | options | params | int8 weights KB | MACs (M) | largest activation KB | peak live KB |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for name, options in ROWS:
        f = zoo.figures(name, **options)
        label = " ".join(f"--{k.replace('_', '-')} {v}" for k, v in options.items()) or "defaults"
        print(f"| {name} | {label} | {f['params']:,} | {f['int8_weight_bytes'] / 1024:.2f} | "
              f"{f['macs'] / 1e6:.1f} | {f['largest_activation_bytes'] / 1024:.1f} | "
              f"{f['peak_live_bytes'] / 1024:.1f} |")


if __name__ == "__main__":
    main()
