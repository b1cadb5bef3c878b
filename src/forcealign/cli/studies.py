"""``forcealign robustness``, ``xy-study``, ``reproduce`` and ``fit``: their options checked, the pipeline run, the report written.

The pipelines (``forcealign.pipeline``) compute and record; the reports
(``forcealign.reports``) render what they recorded. Each function here checks what it
can against the light config modules first (``pipeline.perturbations``,
``pipeline.scales``, ``pipeline.study_config``), then loads and runs the pipeline (Drake,
torch) and renders.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, cast

import typer

from forcealign.cli.errors import UsageError
from forcealign.parallel import Backend
from forcealign.pipeline.perturbations import LEVELS, Level, load_perturbation, perturbation_presets

if TYPE_CHECKING:
    from forcealign.fasten.config import ReferenceName
    from forcealign.pipeline.fasteners import FitConfig
    from forcealign.pipeline.study_config import Size, XyStudyConfig


def _size(text: str, option: str) -> Size:
    if text.strip() == "all":
        return "all"
    try:
        return int(text.replace("_", "").replace(",", ""))
    except ValueError:
        raise UsageError(f"{option} {text!r}: must be a sample count (e.g. 30000) or 'all'") from None


def study_config(
    *, sizes: str, ablation_size: str, trials: int, seed: int, ensemble: int, overrides: list[str], task: str | None = None
) -> XyStudyConfig:
    """The x-y study's config from the command line (sizes as counts or 'all')."""
    from forcealign.pipeline.study_config import XyStudyConfig

    return XyStudyConfig(
        task=task, sizes=tuple(_size(t, "--sizes") for t in sizes.split()), ablation_size=_size(ablation_size, "--ablation-size"),
        trials=trials, seed=seed, ensemble=ensemble, training_overrides=tuple(overrides),
    )


def run_xy_study(
    *, data: Path, out: Path, config: XyStudyConfig, unseen: Path | None, wrench_map: Path | None, workers: int, progress: bool
) -> str:
    from forcealign.pipeline.xy_study import load_wrench_map, run
    from forcealign.reports.xy_study import write_study_report

    study = run(data=data, out=out, study=config, unseen=unseen, wrench_map=wrench_map, workers=workers, progress=progress, log=typer.echo)
    markdown, _ = write_study_report(study, out, load_wrench_map(study))
    return markdown.read_text()


def run_robustness(
    *, out: Path, paper_model: Path | None, scan_model: Path | None, scan_fine_model: Path | None, perturbations: list[str] | None,
    scan_reference: ReferenceName | None = None, oracle_error: tuple[float, float] = (0.0, 0.0),
    levels: list[str] | None, task: str, trials: int, twice_trials: int, paper_trials: int | None = None, workers: int, seed: int, scan_overrides: list[str],
    scan_strategy_overrides: list[str], progress: bool, update: list[Path] | None = None,
) -> str:
    """Every row of the robustness study (both methods that have a model, scan and turn
    instead with ``scan_reference``'s predictor where given); the table and
    figure are redrawn after each row, and the table printed at the end. ``update``: pages
    whose marked table block is rewritten with the rows (checked before anything runs)."""
    from forcealign.reports.document import check_document

    for page in update or ():
        check_document(page)
    unknown = [name for name in levels or () if name not in LEVELS]
    if unknown:
        raise UsageError(f"--level {unknown[0]}: the levels are {', '.join(LEVELS)}")
    names = perturbations or list(perturbation_presets())
    for name in names:
        load_perturbation(name)  # an unknown name is refused now, not after the rows before it
    from forcealign.pipeline.robustness import MethodSetup
    from forcealign.pipeline.robustness import run as run_study
    from forcealign.reports.robustness import update_document, write_report

    methods = []
    if paper_model is not None:
        methods.append(MethodSetup("paper", paper_model, trials=paper_trials))
    if scan_model is not None or scan_reference is not None:
        methods.append(MethodSetup("scan-turn", scan_model, scan_fine_model, tuple(scan_overrides), tuple(scan_strategy_overrides),
                                   scan_reference, oracle_error))
    chosen_levels = tuple(dict.fromkeys(cast(list[Level], levels) or LEVELS))
    rows = run_study(out=out, methods=methods, perturbations=names, levels=chosen_levels, task=task, trials=trials,
                     twice_trials=twice_trials, workers=workers, seed=seed, progress=progress, log=typer.echo,
                     on_rows=lambda finished: write_report(finished, out))
    for page in update or ():
        update_document(page, rows)
    return (out / "robustness.md").read_text() if rows else "no rows"


def run_reproduce(*, scale: str, out: Path, workers: int, backend: Backend, address: str | None, progress: bool) -> str:
    from forcealign.pipeline.scales import load_scale

    chosen = load_scale(scale)
    from forcealign.pipeline.reproduce import run
    from forcealign.reports.reproduction_report import write_report

    markdown, page = write_report(run(scale=chosen, out=out, workers=workers, backend=backend, address=address, progress=progress,
                                      log=typer.echo))
    return f"wrote {markdown} and {page}"


def fit_config(
    *, fastener: str | None, head_across_flats: float | None, head_height: float | None, socket_across_flats: float | None,
    socket_depth: float | None, socket_chamfer: float | None, scale: float, epochs: int | None, ensemble: int, check_trials: int,
) -> FitConfig:
    """The fit ``forcealign fit`` asks for: a preset's fastener, or one of the dimensions given."""
    from forcealign.pipeline.fasteners import FitConfig, load_fastener
    from forcealign.scenario import FastenerConfig

    dimensions = {"--head-across-flats": head_across_flats, "--head-height": head_height, "--socket-across-flats": socket_across_flats}
    given = [option for option, value in dimensions.items() if value is not None]
    if fastener is not None and (given or socket_depth is not None or socket_chamfer is not None):
        raise UsageError(f"--fastener {fastener} names the dimensions: give it or {', '.join(dimensions)}, not both")
    if fastener is not None:
        name, chosen = fastener, load_fastener(fastener).fastener
    else:
        missing = [option for option in dimensions if option not in given]
        if missing:
            raise UsageError(f"give --fastener NAME, or every dimension ({', '.join(missing)} missing)")
        assert head_across_flats is not None and head_height is not None and socket_across_flats is not None
        depth = socket_depth if socket_depth is not None else 2.0 * head_height / 3.0
        name, chosen = "custom", FastenerConfig(
            head_across_flats=head_across_flats, head_height=head_height, socket_across_flats=socket_across_flats, socket_depth=depth,
            socket_chamfer=socket_chamfer or 0.0,
        )
    return FitConfig(fastener_name=name, fastener=chosen, scale=scale, epochs=epochs, ensemble=ensemble, check_trials=check_trials)


def run_fit(*, config: FitConfig, out: Path, workers: int, backend: Backend, address: str | None, progress: bool) -> str:
    from forcealign.pipeline.fit import CARD_FILE, run

    card = run(config=config, out=out, workers=workers, backend=backend, address=address, progress=progress, log=typer.echo)
    return f"{card.describe()}\nwrote {out / CARD_FILE}"
