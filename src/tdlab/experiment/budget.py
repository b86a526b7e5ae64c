"""What a run will need, estimated from its configurations before anything is allocated.

A study of a few lines can ask for more than any machine has: ``--seeds
100000000``, ``features.bins: [1000, 1000, 1000, 1000]`` (10¹² states per
Q-table), ``episodes: 10**12``.  :func:`estimate` computes, from the validated
configurations and their environments' spaces alone (no agent built, no table
drawn), an upper estimate of

- **memory**: every agent's Q-table or weights (×2: the agents' own arrays and
  the engine's stacked copy) and random features; the snapshots; the episode
  records (the engine's record arrays, one entry per agent and episode; the
  records then stream to disk, so beyond them only a bounded buffer and one
  slice of the episodes table being written are held: :mod:`tdlab.engine.spill`);
  a fixed overhead per agent (its Python objects) and per run (compiled kernels
  and libraries);
- **records on disk**: the run folder's files, uncompressed (the files are
  compressed, so they are usually much smaller), plus room for the figures;
- **agent-steps**: Σ over agents of (training + evaluation + test episodes) × the step cap,
  the most steps the run can take;
- **work**: Σ over agents of their agent-steps × the operations of one step
  that the study's inputs control (:func:`step_operations`: the robot's ray
  samples, ``rays × ray_range / ray_step``; the features computed and the
  action values summed, which grow with feature counts, polynomial degrees,
  Fourier orders, RBF centres and tilings; traces walked) — a run of 150
  agent-steps can still be months of work if each step is.

:meth:`Budget.check_memory`, :meth:`Budget.check_disk` and
:meth:`Budget.check_steps` refuse, with a :class:`~tdlab.errors.UserError` that
names the keys behind the largest cost, a run that cannot fit in this
machine's available memory (``MemAvailable``, and a cgroup's limit if lower),
whose records cannot fit in the output folder's free disk space, or whose
step bound is beyond :data:`MAX_AGENT_STEPS`, or whose work is beyond :data:`MAX_WORK`.  On a machine where the detected
numbers are wrong (or for a run that is meant for a larger machine), the
environment variables ``TDLAB_MEMORY_LIMIT``, ``TDLAB_DISK_LIMIT`` (a size:
``64GiB``, ``500GB``, ``2T``; ``none`` turns the check off) and
``TDLAB_MAX_AGENT_STEPS`` and ``TDLAB_MAX_WORK`` (a number, or ``none``) replace them.
"""

from __future__ import annotations

import math
import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

from tdlab.errors import UserError
from tdlab.excerpt import excerpt
from tdlab.experiment.config import DENSE_FEATURE_KINDS, VisitCountStepSize
from tdlab.reading import size_text

FLOAT = 8  # bytes of a float64 / int64
#: What a run loads beyond ``import tdlab`` whatever its size: compiled kernels, statistics, figures
#: (measured ~50-70 MiB, see benchmarks/README.md).
RUN_OVERHEAD = 96 * 2**20
#: Copies of a slice of the episodes table alive at once while it is written (per-agent frames,
#: their concatenation, the column reorder, the Arrow table).
TABLE_COPIES = 4
#: Python objects of one agent (its dataclass, array headers, random stream, one table frame).
AGENT_OVERHEAD = 8 * 1024
#: Bytes per episode record in memory: return, length, ε (and one per statistic), in the engine's
#: arrays; then the episodes table's columns (of the buffered rows and the slice being written).
RECORD_COLUMNS = 3
TABLE_COLUMNS = 7  # agent, config, seed, phase, episode, return, length, epsilon: ~7 words
#: Room kept for one figure: 8 per run, and 2 per configuration with snapshots (heatmaps, Q-maps).
FIGURE_BYTES = 512 * 1024
#: The most configurations a study may expand to (cases × the grid's cross product).
MAX_CONFIGURATIONS = 10_000
#: The most agent-steps a run may be bounded by: 10¹⁵ is months at 10⁸ agent-steps per second.
MAX_AGENT_STEPS = 10**15
#: The most operations a run may be bounded by (agent-steps × the operations of one step):
#: 10¹⁶ is months at 10⁹ operations per second.
MAX_WORK = 10**16
#: Share of the available memory a run may plan to use (the rest: the interpreter, figures, the OS).
MEMORY_SHARE = 0.85

MEMORY_VARIABLE = "TDLAB_MEMORY_LIMIT"
DISK_VARIABLE = "TDLAB_DISK_LIMIT"
STEPS_VARIABLE = "TDLAB_MAX_AGENT_STEPS"
WORK_VARIABLE = "TDLAB_MAX_WORK"


# ------------------------------------------------------------------ the design's size
def count_configurations(raw: dict) -> int | None:
    """Cases × Π grid list lengths of a raw study, or None if its grid or cases are not yet well formed."""
    grid, cases = raw.get("grid") or {}, raw.get("cases") or []
    if not isinstance(grid, dict) or not isinstance(cases, list):
        return None
    if not all(isinstance(v, list) for v in grid.values()):
        return None
    return max(1, len(cases)) * math.prod(len(v) for v in grid.values())


def check_design(raw: dict) -> None:
    """Refuse a study whose grid and cases expand to more than :data:`MAX_CONFIGURATIONS` configurations.

    Runs before the configurations are expanded and validated one by one, so
    ten grid keys of ten values each are refused at once instead of building
    10¹⁰ configurations.
    """
    n = count_configurations(raw)
    if n is not None and n > MAX_CONFIGURATIONS:
        grid = raw.get("grid") or {}
        sizes = " × ".join([f"{len(raw.get('cases') or [])} cases"] * bool(raw.get("cases"))
                           + [f"{len(v)} {k}" for k, v in grid.items()][:6])
        raise UserError(f"grid: expands to {n:,} configurations ({sizes}), more than the limit of "
                        f"{MAX_CONFIGURATIONS:,}; split the study or vary fewer keys at once")


# ------------------------------------------------------------------ the estimate
@dataclass(frozen=True)
class Part:
    """One cost of a run: what it is, its bytes, and the study keys that drive it."""

    name: str
    bytes: int
    keys: str


@dataclass(frozen=True)
class Budget:
    """What a run needs: memory, records on disk and agent-steps (upper estimates)."""

    agents: int
    configurations: int
    memory: list[Part] = field(default_factory=list)
    disk: list[Part] = field(default_factory=list)
    agent_steps: int = 0
    steps_keys: str = ""
    #: Operations of the whole run (Σ agent-steps × :func:`step_operations`) and of its costliest step.
    work: int = 0
    step_work: int = 0
    work_keys: str = ""

    @property
    def memory_bytes(self) -> int:
        return sum(p.bytes for p in self.memory)

    @property
    def disk_bytes(self) -> int:
        return sum(p.bytes for p in self.disk)

    def describe(self) -> str:
        """One line for the start of a run: ``≈ 12.3 MiB of memory, ≤ 4.0 MiB on disk, ≤ 1.2e+06 agent-steps``."""
        return (f"needs ≈ {size_text(self.memory_bytes)} of memory, ≤ {size_text(self.disk_bytes)} on disk, "
                f"≤ {_count(self.agent_steps)} agent-steps (≤ {_count(self.work)} operations)")

    def as_dict(self) -> dict[str, Any]:
        """The estimate as plain data (``run.json`` records it)."""
        return {"memory_bytes": self.memory_bytes, "disk_bytes": self.disk_bytes, "agent_steps": self.agent_steps,
                "operations": self.work, "operations_per_step": self.step_work,
                "memory": {p.name: p.bytes for p in self.memory}, "disk": {p.name: p.bytes for p in self.disk}}

    # -------------------------------------------------------------- refusing
    def check_memory(self, available: int | None = None) -> None:
        """Refuse a run whose memory estimate exceeds this machine's available memory (see the module)."""
        limit = _limit_from_environment(MEMORY_VARIABLE)
        if limit is _OFF:
            return
        if limit is None:
            limit = available if available is not None else int(MEMORY_SHARE * available_memory())
            source = f"{MEMORY_SHARE:.0%} of this machine's available memory"
        else:
            source = f"{MEMORY_VARIABLE}"
        if self.memory_bytes > limit:
            top = max(self.memory, key=lambda p: p.bytes)
            raise UserError(f"{top.keys}: the run needs ≈ {size_text(self.memory_bytes)} of memory, more than "
                            f"{size_text(limit)} ({source}); {top.name} alone take ≈ {size_text(top.bytes)}. "
                            f"Make them smaller, or on a larger machine set {MEMORY_VARIABLE}=SIZE")

    def check_disk(self, target: str | Path) -> None:
        """Refuse a run whose records cannot fit in the free space of ``target``'s file system."""
        limit = _limit_from_environment(DISK_VARIABLE)
        if limit is _OFF:
            return
        if limit is None:
            limit, source = free_disk(target), f"free on the disk of {target}"
        else:
            source = DISK_VARIABLE
        if self.disk_bytes > limit:
            top = max(self.disk, key=lambda p: p.bytes)
            raise UserError(f"{top.keys}: the run folder needs up to {size_text(self.disk_bytes)}, more than "
                            f"{size_text(limit)} ({source}); {top.name} alone up to {size_text(top.bytes)}. "
                            f"Make them smaller, choose another --out, or set {DISK_VARIABLE}=SIZE")

    def check_steps(self) -> None:
        """Refuse a run that may take more than :data:`MAX_AGENT_STEPS` agent-steps (then :meth:`check_work`)."""
        limit = _limit_from_environment(STEPS_VARIABLE, sizes=False)
        if limit is not _OFF and self.agent_steps > (MAX_AGENT_STEPS if limit is None else limit):
            limit = MAX_AGENT_STEPS if limit is None else limit
            raise UserError(f"{self.steps_keys}: the run may take up to {_count(self.agent_steps)} agent-steps, "
                            f"more than the limit of {_count(limit)} (months of computing); make them smaller, "
                            f"or set {STEPS_VARIABLE}=N")
        self.check_work()

    def check_work(self) -> None:
        """Refuse a run whose agent-steps × operations per step exceed :data:`MAX_WORK`."""
        limit = _limit_from_environment(WORK_VARIABLE, sizes=False)
        if limit is _OFF:
            return
        limit = MAX_WORK if limit is None else limit
        if self.work > limit:
            raise UserError(f"{self.work_keys}: the run may take up to {_count(self.work)} operations "
                            f"({_count(self.step_work)} in one agent-step), more than the limit of {_count(limit)} "
                            f"(months of computing); make them smaller, or set {WORK_VARIABLE}=N")


def dense_feature_count(features, obs_dim: int) -> int:
    """Features per action of a polynomial, Fourier or RBF map over ``obs_dim`` dimensions."""
    if features.kind == "rbf":
        centres = features.centres if isinstance(features.centres, list) else [features.centres] * obs_dim
        return math.prod(centres)
    if features.kind == "fourier" and features.coupling == "independent":
        return 1 + obs_dim * features.order
    return (features.order + 1) ** obs_dim


def step_operations(study, space) -> tuple[int, str]:
    """(operations of one agent-step that the study controls, the keys behind their largest share).

    An upper estimate of the arithmetic of one step: the environment's own
    (the robot marches ``rays × ray_range / ray_step`` samples; other kernels a
    few operations), computing the features (``obs_dim`` operations each;
    a polynomial's repeated products ``obs_dim × order``), summing every
    action's value over them, and walking the eligibility traces (dense
    traces: every weight; listed traces: at most the entries an episode can
    visit).
    """
    from tdlab.envs.compiled import COMPILED_ENVS

    spec = COMPILED_ENVS.get(study.env.id) if space.on_kernel else None
    env_ops = spec.step_cost(study.env.kwargs) if spec is not None else 1
    env_keys = "env.ray_step, env.ray_range, env.rays" if spec is not None and spec.step_cost_of else "env.id"
    features, k, n_actions = study.features, space.obs_dim, space.n_actions
    if features.kind == "random_units":
        n_features, active, per_feature = features.n_features, features.n_features, k
        keys = "features.units_per_scale, features.scales"
    elif features.kind == "tiles":
        n_features, active, per_feature = features.iht_size, features.tilings, k
        keys = "features.tilings"
    elif features.kind in DENSE_FEATURE_KINDS:
        n_features = active = dense_feature_count(features, k)
        per_feature = k * features.order if features.kind == "polynomial" else k
        keys = "features.centres" if features.kind == "rbf" else "features.order"
    else:  # a table: one index (binning is one operation per dimension)
        n_features = math.prod(features.bins) if features.kind == "bins" else (space.n_discrete or 1)
        active, per_feature = 1, k
        keys = "features.bins" if features.kind == "bins" else "env.id"
    feature_ops = active * (per_feature + n_actions)
    trace_ops = 0
    if study.learner.lambda_ is not None:
        weights = n_actions * n_features
        listed = features.kind in ("tiles", "bins", "discrete")
        trace_ops = min(weights, space.max_steps * active) if listed else weights
    shares = {env_keys: env_ops, keys: feature_ops, "learner.lambda, " + keys: trace_ops}
    return env_ops + feature_ops + trace_ops, max(shares, key=shares.get)


def estimate(configurations: Sequence, spaces: Sequence) -> Budget:
    """The :class:`Budget` of a run: ``configurations`` with their ``spaces`` (one per configuration).

    ``spaces[i]`` has ``obs_dim``, ``n_actions``, ``n_discrete`` (or None),
    ``max_steps`` and ``n_stats`` (see :func:`tdlab.engine.configuration_spaces`).
    """
    agents = tables = units = snapshots = rows = steps = work = step_work = 0
    work_keys = ""
    width = 0
    largest: dict[str, tuple[int, Any]] = {}  # cost → (its size, the study of the configuration that costs most)

    def note(cost: str, size: int, study) -> None:
        if cost not in largest or size > largest[cost][0]:
            largest[cost] = (size, study)

    n_stats = max([s.n_stats for s in spaces] + [0])
    tabular = linear = tiled = False
    for configuration, space in zip(configurations, spaces):
        study = configuration.study
        n = study.seeds
        features = study.features
        if features.kind == "random_units":
            n_features = len(features.scales) * features.units_per_scale
            per_agent_units = n_features * (space.obs_dim + 1)
            linear = True
        elif features.kind == "tiles":
            n_features = features.iht_size  # weights per action: one per entry of the index hash table
            per_agent_units = n_features * (space.obs_dim + 1) + 2 * n_features  # the IHT's keys and slots
            linear = tiled = True
        elif features.kind in DENSE_FEATURE_KINDS:
            n_features = dense_feature_count(features, space.obs_dim)
            per_agent_units = n_features * (space.obs_dim + 2)  # the family's matrix, step sizes, scaling
            linear = True
        else:
            n_features = math.prod(features.bins) if features.kind == "bins" else (space.n_discrete or 1)
            per_agent_units = 0
            tabular = True
        w = space.n_actions * n_features
        w_held = w * (2 if isinstance(study.learner.alpha, VisitCountStepSize) else 1)  # and N(s, a)
        w_held += w if study.learner.rule == "double_q" else 0  # double Q-learning's second estimate Q2
        episodes = study.engine_episodes
        agents += n
        tables += n * w_held
        units += n * per_agent_units
        snapshots += n * len(study.snapshot_moments()) * w
        rows += n * (episodes - study.episodes + study.episodes // study.record.every)  # the rows recorded
        steps += n * episodes * space.max_steps
        per_step, keys = step_operations(study, space)
        work += n * episodes * space.max_steps * per_step
        if per_step > step_work:
            step_work, work_keys = per_step, keys
        width = max(width, episodes)
        note("tables", w, study)
        note("records", episodes, study)
        note("steps", episodes * space.max_steps, study)
        note("work", episodes * space.max_steps * per_step, study)
    n_keys = len({k for c in configurations for k in c.values})
    n_snapshot_configs = sum(1 for c in configurations if c.study.snapshots)
    table_name = "Q-tables" if tabular and not linear else "weights" if linear and not tabular else "Q-tables and weights"
    table_keys = "features.bins" if tabular and not linear else "features.units_per_scale, features.scales"
    if tiled and not tabular:
        table_keys = "features.iht_size"
    if tabular and linear:
        table_keys = "features.bins, features.units_per_scale"

    def named(keys: str, cost: str) -> str:
        """``"episodes, seeds"`` → ``"episodes=20000, seeds=100000000"`` with the costliest configuration's values."""
        if not largest:
            return keys
        study = largest[cost][1]
        return ", ".join(f"{k}={excerpt(_value_of(study, k), 30)}" for k in keys.split(", "))

    table_keys = named(f"{table_keys}, seeds", "tables")
    record_keys = named("episodes, test_episodes, seeds", "records")
    per_record = (RECORD_COLUMNS + n_stats) * FLOAT
    per_row = (TABLE_COLUMNS + n_stats + n_keys) * FLOAT
    memory = [
        Part(table_name, 2 * tables * FLOAT, table_keys),
        Part("random features", units * FLOAT, table_keys),
        Part("snapshots", snapshots * FLOAT, f"{named('snapshots', 'tables')}, {table_keys}"),
        Part("episode records", agents * width * per_record + streamed_records(rows, per_row), record_keys),
        Part("agents", agents * AGENT_OVERHEAD, named("seeds", "records")),
        Part("compiled engine and libraries", RUN_OVERHEAD, "the run itself"),
    ]
    disk = [
        Part("episodes.parquet", rows * per_row, record_keys),
        Part("learned.npz", (tables + units) * FLOAT, table_keys),
        Part("snapshots.npz", snapshots * FLOAT, f"{named('snapshots', 'tables')}, {table_keys}"),
        Part("agents.csv and figures", agents * 128 + FIGURE_BYTES * (2 * n_snapshot_configs + 8), named("seeds", "records")),
    ]
    return Budget(agents=agents, configurations=len(configurations), memory=memory, disk=disk, agent_steps=steps,
                  steps_keys=named("episodes, test_episodes, env.max_episode_steps, seeds", "steps"),
                  work=work, step_work=step_work,
                  work_keys=named(f"{work_keys or 'env.id'}, episodes, env.max_episode_steps, seeds", "work"))


def streamed_records(rows: int, per_row: int) -> int:
    """Memory of the records beyond the engine's arrays: the spill's buffer and one slice being written."""
    from tdlab.engine.spill_sizes import BUFFER_ROWS, SLICE_ROWS

    return min(rows, BUFFER_ROWS) * per_row + TABLE_COPIES * min(rows, SLICE_ROWS) * per_row


def _value_of(study, key: str):
    """The value of dotted ``key`` in a validated study (None where it has none)."""
    node: Any = study
    for part in key.split("."):
        node = getattr(node, "lambda_" if part == "lambda" else part, None)
    return node


# ------------------------------------------------------------------ the machine
def available_memory() -> int:
    """Bytes of memory a new allocation can get: ``MemAvailable``, or the cgroup's room if that is less."""
    candidates = []
    try:
        with open("/proc/meminfo") as handle:
            for line in handle:
                if line.startswith("MemAvailable:"):
                    candidates.append(int(line.split()[1]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    try:
        with open("/sys/fs/cgroup/memory.max") as handle:
            text = handle.read().strip()
        if text != "max":
            with open("/sys/fs/cgroup/memory.current") as handle:
                candidates.append(int(text) - int(handle.read().strip()))
    except (OSError, ValueError):
        pass
    if not candidates:
        try:
            candidates.append(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
        except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
            return 1 << 62
    return max(0, min(candidates))


def free_disk(target: str | Path) -> int:
    """Free bytes on the file system that holds ``target`` (or its nearest existing parent)."""
    path = Path(target).absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    try:
        return shutil.disk_usage(path).free
    except OSError:  # pragma: no cover - an unreadable mount: do not block the run on it
        return 1 << 62


# ------------------------------------------------------------------ sizes people write
_OFF = object()
_UNITS = {"": 1, "b": 1, "k": 10**3, "kb": 10**3, "kib": 2**10, "m": 10**6, "mb": 10**6, "mib": 2**20,
          "g": 10**9, "gb": 10**9, "gib": 2**30, "t": 10**12, "tb": 10**12, "tib": 2**40,
          "p": 10**15, "pb": 10**15, "pib": 2**50}


def parse_size(text: str, name: str = "size") -> int:
    """``'64GiB'`` → 68719476736, ``'500GB'``, ``'2T'``, ``'1e12'``; a clear error otherwise."""
    match = re.fullmatch(r"\s*([0-9]+(?:\.[0-9]*)?(?:e[0-9]+)?)\s*([a-z]*)\s*", str(text).lower())
    if not match or match.group(2) not in _UNITS:
        raise UserError(f"{name}: expected a size such as 64GiB, 500GB or 2T, or 'none' (got {str(text)[:40]!r})")
    value = float(match.group(1)) * _UNITS[match.group(2)]
    if not math.isfinite(value):
        raise UserError(f"{name}: {str(text)[:40]!r} is too large; use 'none' to turn the check off")
    return int(value)


def _limit_from_environment(variable: str, sizes: bool = True):
    """The override in ``variable``: a number of bytes (or of steps), ``_OFF`` for ``none``, None if unset."""
    text = os.environ.get(variable, "").strip()
    if not text:
        return None
    if text.lower() in ("none", "off", "unlimited"):
        return _OFF
    if sizes:
        return parse_size(text, variable)
    try:
        return int(float(text))
    except (ValueError, OverflowError):
        raise UserError(f"{variable}: expected a number of agent-steps or 'none' (got {text[:40]!r})") from None


def _count(n: int) -> str:
    return f"{n:,}" if n < 10**7 else f"{n:.2e}"
