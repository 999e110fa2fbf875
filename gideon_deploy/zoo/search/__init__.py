"""Hardware-aware differentiable architecture search (the paper's DNAS), see docs/search.md.

- space.py: the search space, the architecture JSON and its validation (no torch);
- archnet.py: the Gideon network of an architecture, its ONNX;
- costtable.py: per-candidate latency / peak / weights from `estimate`, cached;
- supernet.py: the super-network, Gumbel-softmax sampling, annealing, the expected cost;
- search.py: the search loop (distillation losses + cost penalty), checkpoints, the result.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["check_arch", "search_architecture"]


def check_arch(arch, target=None) -> dict:
    """`estimate`'s latency, peak and weights of the ONNX of ``arch`` (seeded weights: the cost
    does not depend on them), as `compile` plans it."""
    from ...target import load_target
    from .costtable import measure_arch

    fig = measure_arch(arch, load_target("stm32n6") if target is None else target, None)
    return {"latency_ms": fig["latency_ms"], "peak_bytes": fig["peak_bytes"], "weights_bytes": fig["weights_bytes"],
            "plan": fig["plan"]}


def search_architecture(teacher: str | Path, images: list[str | Path], output: str | Path, *,
                        space: dict[str, Any] | None = None, config=None, checkpoint: str | Path | None = None,
                        cache: str | Path | None = None, progress=None) -> dict:
    """Run (or resume) the search and write the architecture JSON to ``output``; returns the summary.

    ``space``: Space fields (slots, ops, widths, norm, act, desc_dim, height, width);
    ``config``: a SearchConfig; ``cache``: the folder of the cost table and the
    teacher targets (default: gideon-search-cache in the temp directory)."""
    from ...errors import BadInputError
    from ...fileio import check_output_path, write_atomically
    from ...imageio import optional_import
    from ..distill.teacher import Teacher
    from .costtable import build_table, default_cache
    from .search import SearchConfig, check_limits, run_search, search_json
    from .space import Space, arch_json_text

    optional_import("cv2", "eval", "the search (its augmentation warps with OpenCV)")
    if not images:
        raise BadInputError("--images: give at least one folder of training photos")
    check_output_path(output)
    cfg = config or SearchConfig()
    cfg.space = dict(space or {})
    check_limits(cfg)
    sp = Space(**cfg.space)
    if cfg.crop % 8 or not 8 <= cfg.crop <= min(sp.height, sp.width):
        raise BadInputError(f"--crop {cfg.crop}: a multiple of 8 within the input size {sp.height}x{sp.width}")
    t = Teacher(teacher, threshold=cfg.kp_threshold)
    if tuple(t.size) != (sp.height, sp.width):
        raise BadInputError(f"--teacher {t.path.name} takes {t.size[0]}x{t.size[1]}: give --height {t.size[0]} "
                            f"--width {t.size[1]} (the deployment size, at which the cost is measured)")
    folder = Path(cache) if cache is not None else default_cache()
    table = build_table(sp, cache=folder, progress=(lambda i, n: progress("cost table", i, n, {}))
                        if progress else None)
    net, summary = run_search(t, images, sp, table, cfg, None if checkpoint is None else Path(checkpoint),
                              folder, progress)
    compiled = check_arch(summary["arch"])
    text = arch_json_text(summary["arch"], search_json(summary, cfg, compiled))
    summary["path"] = str(write_atomically(output, text))
    summary["estimate"] = compiled
    summary["table_json"] = table.to_json()
    return summary
