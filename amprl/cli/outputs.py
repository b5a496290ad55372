"""Output files named on the command line: checked before any work is done."""

from __future__ import annotations

from pathlib import Path

from amprl.errors import AmprlError

FORCE_HELP = "Overwrite the output file if it exists."


def check_output_file(path: Path, flag: str, suffixes: tuple[str, ...], force: bool) -> None:
    """Refuse an output path that cannot be written as asked, before any work is done."""
    if path.is_dir():
        raise AmprlError(f"{flag} {path}: is a folder; give a file name ending in {' or '.join(suffixes)}")
    if path.suffix.lower() not in suffixes:
        raise AmprlError(f"{flag} {path}: cannot write '{path.suffix or '(no extension)'}'; use {', '.join(suffixes)}")
    parent = next((q for q in path.parents if q.exists()), None)
    if parent is not None and not parent.is_dir():
        raise AmprlError(f"{flag} {path}: {parent} is a file, not a folder")
    if path.exists() and not force:
        raise AmprlError(f"{flag} {path}: already exists; pass --force to overwrite it")


def plot_formats() -> tuple[str, ...]:
    from matplotlib.figure import Figure

    return tuple(sorted("." + k for k in Figure().canvas.get_supported_filetypes()))


def check_device(device: str) -> None:
    """``--device`` of the learner, the discriminator and ``amprl train``: cpu, cuda or cuda:N, and usable."""
    if device not in ("cpu", "cuda") and not device.startswith("cuda:"):
        raise AmprlError(f"--device must be cpu or cuda, got '{device}'")
    if device == "cpu":
        return  # (torch not imported: a mistake in the flags after this one is still said in about a second)
    import torch

    if not torch.cuda.is_available():
        raise AmprlError("--device cuda: no CUDA device is available to this torch build")


def run_flag_overrides(overrides: list[str] | None, motion: list[str] | None = None, task: str | None = None,
                       seed: int | None = None, max_samples: int | None = None) -> list[str]:
    """The run flags both drivers take (``amprl train`` and ``amprl cluster up``: --motion, --task, --seed,
    --max-samples), as the config overrides they stand for, after the ``--set`` ones; a bad value is one line."""
    import json

    sets = list(overrides or [])
    if motion:
        sets.append("motion.clips=" + json.dumps(list(motion)))
    if task:
        sets.append(f"task.name={task}")
    if seed is not None:
        if seed < 0:
            raise AmprlError(f"--seed must be >= 0, got {seed}")
        sets.append(f"train.seed={seed}")
    if max_samples is not None:
        if max_samples <= 0:
            raise AmprlError(f"--max-samples must be positive, got {max_samples}")
        sets.append(f"train.max_samples={max_samples}")
    return sets
