"""Type stubs of the compiled core (``action_transfer._core``)."""

from typing import Any, Callable, Optional, Sequence, Union

__version__: str
SHIPPED_MAPS: list[str]

def shipped_map(name: str) -> Optional[str]:
    """The text of the shipped map ``name``, or None."""

def read_task_file(path: str) -> str:
    """The text of a map or JSON MDP file, read as ``atx`` reads one (only a
    regular file, within the size limit for tasks); ``ValueError`` otherwise."""

SOLUTION_LIMIT: int

def read_solution_file(path: str) -> bytes:
    """The bytes of a saved solution file, read as ``atx`` reads an input
    (only a regular file, at most ``SOLUTION_LIMIT`` bytes): ``ValueError``
    starting with the path otherwise, ``OSError`` if it cannot be opened."""

def write_curve_csv(
    path: str,
    episodes: Sequence[int],
    mean: Sequence[float],
    std_error: Sequence[float],
    ci95_lower: Sequence[float],
    ci95_upper: Sequence[float],
    raw_mean: Sequence[float],
) -> None:
    """Writes a mean learning curve as ``atx learn -o CURVE.csv`` does,
    atomically with ``atx``'s writer."""

def write_solution_file(path: str, contents: bytes) -> None:
    """Writes a saved solution atomically with ``atx``'s writer (links
    followed; a device, FIFO or directory refused with ``ValueError``, as is
    more than ``SOLUTION_LIMIT`` bytes; the mode of a replaced file kept,
    ``0666`` less the umask for a new one); ``OSError`` if it fails."""

class ActionSpace:
    """A domain's action set: per action a label, a group and an optional
    real parameter."""

    def __init__(self, groups: Sequence[str], actions: Sequence[tuple[str, int, Optional[float]]]) -> None: ...
    @staticmethod
    def plain(n: int) -> "ActionSpace":
        """``n`` unstructured actions labelled ``"0"``, ``"1"``, ..."""
    def __len__(self) -> int: ...
    @property
    def groups(self) -> list[str]: ...
    @property
    def actions(self) -> list[tuple[str, str, Optional[float]]]:
        """Per action ``(label, group name, parameter or None)``."""
    def find(self, label: str) -> Optional[int]: ...
    def __eq__(self, other: object) -> bool: ...

class ActionSet:
    """Kept actions (indices into the original space) with relevance."""

    def __init__(self, space: ActionSpace, actions: Sequence[int], relevance: Optional[Sequence[float]] = None) -> None: ...
    @staticmethod
    def full(space: ActionSpace) -> "ActionSet": ...
    @staticmethod
    def random_subset(space: ActionSpace, size: int, seed: Optional[int] = None) -> "ActionSet":
        """``size`` actions drawn uniformly (``seed=None``: a seed drawn from
        the operating system's entropy, recorded as the set's ``seed``)."""
    @staticmethod
    def from_json(text: Union[str, bytes, bytearray], space: ActionSpace) -> "ActionSet":
        """Reads an action-set document as ``atx transfer`` writes it
        (``ValueError`` starting ``text: `` otherwise)."""
    @staticmethod
    def union(sets: Sequence["ActionSet"], sources: Sequence[str]) -> "ActionSet":
        """The set of several auxiliary tasks, as ``atx transfer A B`` makes
        it: ``sets`` united, relevances averaged, ``sources`` (one distinct
        name per set) in the provenance; diagnostics ``{"sources": {name:
        ...}, "warnings": [...]}``."""
    def to_json(self) -> str:
        """The document exactly as ``atx transfer -o SET.json`` writes it."""
    @property
    def actions(self) -> list[int]: ...
    @property
    def relevance(self) -> list[float]: ...
    @property
    def labels(self) -> list[str]: ...
    @property
    def groups(self) -> list[str]: ...
    @property
    def params(self) -> list[Optional[float]]: ...
    @property
    def method(self) -> Optional[str]: ...
    @property
    def seed(self) -> Optional[int]:
        """The seed recorded in the set's provenance, or None."""
    @property
    def provenance_json(self) -> str: ...
    @property
    def diagnostics(self) -> Optional[dict[str, Any]]:
        """How the learned auxiliary run that made the set went (episodes,
        steps, terminated, terminates, curve, warnings), or None."""
    @property
    def space(self) -> ActionSpace: ...
    def __len__(self) -> int: ...
    def __contains__(self, action: int) -> bool: ...
    def __eq__(self, other: object) -> bool: ...

class World:
    """A grid world (discrete or continuous-state), stepped in Rust."""

    def __init__(self, text: str, name: str, continuous: bool = False, noise: float = 0.05) -> None: ...
    @property
    def continuous(self) -> bool: ...
    @property
    def name(self) -> str: ...
    @property
    def n_states(self) -> Optional[int]: ...
    @property
    def shape(self) -> Optional[tuple[int, int]]: ...
    @property
    def gamma(self) -> float: ...
    @property
    def action_space(self) -> ActionSpace: ...
    def optimum(self) -> Optional[float]: ...
    def optimal_q(self) -> Optional[bytes]:
        """``Q*`` (discrete world) as little-endian ``float64`` bytes, one row of ``n_actions`` per state."""
    def decision_states(self) -> Optional[list[int]]:
        """The discrete world's decision states (not every action of equal value)."""
    def seed(self, seed: int) -> None: ...
    def reset(self, start: Any = None) -> Any: ...
    def step(self, action: int) -> tuple[Any, float, bool]: ...
    def render_ansi(self) -> str: ...
    def render_rgb(self, px: int) -> tuple[bytes, int, int]: ...

class Values:
    """A learned ``Q`` over the actions in use (every action, or a set), in the learner's layout."""

    @property
    def actions(self) -> list[int]: ...
    def layout(self) -> str:
        """The layout as JSON (``kind`` ``"table"`` or ``"tiles"``)."""
    def q_bytes(self) -> bytes:
        """The values, little-endian float32, row-major."""
    def row(self, obs: Any) -> list[float]:
        """``Q(obs, .)`` over the actions in use."""
    def greedy(self, obs: Any) -> int:
        """The greedy action at ``obs`` (ties to the lowest)."""
    @staticmethod
    def from_parts(layout: str, actions: Sequence[int], q: bytes, offset: int = 0) -> "Values":
        """Values from ``layout()``, ``actions`` and ``q_bytes()`` (from byte
        ``offset`` of ``q`` on), checked."""
    @staticmethod
    def size_of(layout: str, k: int) -> int:
        """How many values ``layout`` holds for ``k`` actions, checked as
        ``from_parts`` checks it."""
    def non_finite(self) -> int:
        """How many of the values are NaN or infinite."""

class Solution:
    """An auxiliary task's regular set, RTP's set and learned values."""

    @property
    def regular(self) -> ActionSet: ...
    @property
    def rtp(self) -> Optional[ActionSet]: ...
    @property
    def values(self) -> Optional[Values]: ...

def values_set(space: ActionSpace, q: bytes, rows: int, keep: str, tolerance: float) -> Optional[ActionSet]:
    """The set of ``rows`` rows of little-endian ``float64`` action values by the rule ``keep``
    (``"greedy"``, ``"space"`` or ``"within"`` ``tolerance``); None for no rows."""

def tie_tolerance() -> float:
    """The exact solver's tie tolerance (1e-9)."""

def rtp_union(regular: ActionSet, trials: Sequence[ActionSet], phi: float, k: int) -> ActionSet:
    """RTP's set: the regular set and the perturbed heads' sets, relevances averaged."""

def solve_builtin(
    world: World,
    method: str,
    phi: float,
    trials: int,
    episodes: int,
    seed: int,
    solver: str = "q-learning",
    value_range: str = "model",
    total_timesteps: Optional[int] = None,
    polynomial_degree: Optional[int] = None,
    readmit: Optional[dict[str, Union[float, bool]]] = None,
    hook: Optional[Callable[[dict[str, Any]], bool]] = None,
    memory_limit: Union[int, str, None] = None,
) -> Solution: ...
def solve_callback(
    env: Any,
    space: ActionSpace,
    method: str,
    phi: float,
    trials: int,
    episodes: int,
    seed: int,
    gamma: float,
    n_states: Optional[int] = None,
    low: Optional[Sequence[float]] = None,
    high: Optional[Sequence[float]] = None,
    features: Optional[tuple[int, int]] = None,
    value_range: Optional[tuple[float, float]] = None,
    max_episode_steps: int = 1000,
    initial_q: float = 0.0,
    tiles_per_dim: list[int] = ...,
    state_tilings: int = 1,
    region_cells: int = 10,
    relevance_samples: int = 1000,
    total_timesteps: Optional[int] = None,
    polynomial_degree: Optional[int] = None,
    copies: Optional[int] = None,
    readmit: Optional[dict[str, Union[float, bool]]] = None,
    hook: Optional[Callable[[dict[str, Any]], bool]] = None,
    memory_limit: Union[int, str, None] = None,
) -> Solution: ...
def learn_builtin(
    world: World,
    action_set: Optional[ActionSet],
    episodes: int,
    runs: int,
    seed: int,
    checkpoint_every: int,
    label: str,
    epsilon: float = 0.1,
    alpha: float = 0.1,
    tilings: int = 8,
    tile_width: float = 0.08,
    initial_q: float = 10.0,
    threads: Optional[int] = None,
    total_timesteps: Optional[int] = None,
    polynomial_degree: Optional[int] = None,
    hook: Optional[Callable[[dict[str, Any]], bool]] = None,
    memory_limit: Union[int, str, None] = None,
    keep_agents: bool = False,
) -> dict[str, Any]: ...
def learn_callback(
    env: Any,
    eval_env: Any,
    space: ActionSpace,
    action_set: Optional[ActionSet],
    episodes: int,
    runs: int,
    seed: int,
    checkpoint_every: int,
    gamma: float,
    n_states: Optional[int] = None,
    low: Optional[Sequence[float]] = None,
    high: Optional[Sequence[float]] = None,
    features: Optional[tuple[int, int]] = None,
    epsilon: float = 0.1,
    alpha: float = 0.1,
    tilings: int = 8,
    tile_width: float = 0.08,
    initial_q: float = 0.0,
    max_episode_steps: int = 1000,
    state_tilings: int = 8,
    tiles_per_dim: list[int] = ...,
    eval_episodes: int = 10,
    eval_seed: int = 1_000_000,
    eval_horizon: int = 1000,
    eval_name: str = "eval_env",
    total_timesteps: Optional[int] = None,
    polynomial_degree: Optional[int] = None,
    copies: Optional[int] = None,
    hook: Optional[Callable[[dict[str, Any]], bool]] = None,
    memory_limit: Union[int, str, None] = None,
    success: Optional[Callable[[Any, bool, bool, Any], Any]] = None,
    keep_agents: bool = False,
) -> dict[str, Any]: ...

def figure8(
    output: str,
    config: Optional[str] = None,
    quick: bool = False,
    overrides: Sequence[tuple[str, str]] = ...,
    continuous: bool = False,
    continuous_actions: bool = False,
    shard: Optional[tuple[int, int]] = None,
    mountain_car: bool = False,
    progress: bool = True,
) -> Optional[str]: ...
def sweep(
    output: str,
    config: Optional[str] = None,
    grid: Sequence[str] = ...,
    overrides: Sequence[tuple[str, str]] = ...,
    quick: bool = False,
    shard: Optional[tuple[int, int]] = None,
    progress: bool = True,
) -> Optional[str]: ...
def environments_config(
    primary: str,
    auxiliary: Sequence[str],
    config: Optional[str] = None,
    quick: bool = False,
    overrides: Sequence[tuple[str, str]] = ...,
) -> str: ...
def figure8_environments(
    output: str,
    envs: Sequence[Any],
    names: Sequence[str],
    eval_env: Any,
    space: ActionSpace,
    descriptions: Sequence[str],
    config: Optional[str] = None,
    quick: bool = False,
    overrides: Sequence[tuple[str, str]] = ...,
    shard: Optional[tuple[int, int]] = None,
    n_states: Optional[int] = None,
    low: Optional[Sequence[float]] = None,
    high: Optional[Sequence[float]] = None,
    progress: bool = True,
) -> Optional[str]: ...
